"""The poses the odometry stage stored for a route, read back in the frames they are in.

KISS-ICP's estimate (``kiss_icp``) is base_link in the bag's odometry frame
(``odometry.world_frame``); the simulator's ``ground_truth`` is base_link in ``map``.
Labels, dataset and label_quality all read the poses through `stored_poses`, so each
uses the very file, and frame, the others used.
"""

from __future__ import annotations

from collections.abc import Mapping

from marstrav.io.bags import PoseSeries
from marstrav.layout import Layout
from marstrav.odometry.trajectory import read_tum


def stored_poses(cfg: Mapping, terrain: str, route_id: str, source: str | None = None) -> PoseSeries:
    """base_link poses of one route from `source` (default ``odometry.source``), as the
    odometry stage wrote them (`Layout.odometry_poses`); InputError naming a bad file."""
    source = source or cfg.odometry.source
    frame = cfg.odometry.world_frame if source == "kiss_icp" else "map"
    return read_tum(
        Layout.from_paths(cfg.paths).odometry_poses(terrain, source, route_id), frame, cfg.odometry.base_frame
    )
