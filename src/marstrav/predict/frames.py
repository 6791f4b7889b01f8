"""Network input frames of a user's bag, built exactly as the dataset stage builds them.

`marstrav.data.build.segment_frames` is the dataset's own frame loop (deskew, crop,
cap, past sweeps of ``dataset.accumulate``, colours from the time-nearest camera frame,
the image resized to ``dataset.image_hw``); it runs here on the bag as a one-segment
"route", with ``lidar_stride`` = ``--every``. It also crops a label from a TC map;
a bag to predict has none, so it gets an empty one-cell map and the (all-masked) crop
is dropped.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterator
from pathlib import Path
from typing import NamedTuple

import numpy as np

from marstrav.errors import InputError
from marstrav.io.bags import PoseSeries, Topics


class InputFrame(NamedTuple):
    scan_index: int  # position of the scan among the bag's messages on the LiDAR topic
    stamp_ns: int  # the scan's header stamp
    points: np.ndarray  # (n, 7) float32 x, y, z [m, base_link], r, g, b, colour_valid
    image: np.ndarray  # (H, W, 3) uint8, as the dataset stores it
    pose: np.ndarray  # (7,) x, y, z, qx, qy, qz, qw of the base frame in the poses' frame


def _no_labels():
    from marstrav.labels.bgk import GridGeometry, TCMap

    geometry = GridGeometry((0.0, 0.0), 1.0, (1, 1))
    return TCMap(
        values=np.full((1, 1), np.nan), mask=np.zeros((1, 1), bool), support=np.zeros((1, 1)), geometry=geometry
    )


def bag_segment(bag: Path):
    """The bag as the dataset's Segment (frame ids, hence any point-cap draw, name the bag)."""
    from marstrav.data.build import Segment

    return Segment(
        terrain="bag",
        route_id=bag.name,
        base_route_id=bag.name,
        split="test",
        speed_mps=0.0,
        bag=bag.name,
        bag_path=bag,
        tc_map_path=Path("-"),
    )


def frame_context(cfg, bag: Path, topics: Topics, every: int):
    """The dataset's BuildContext for this bag, every `every`-th scan a frame."""
    from marstrav.data.build import build_context

    try:
        ctx = build_context(cfg, [bag_segment(bag)], topics)
    except (ValueError, TypeError) as err:
        if isinstance(err, InputError):
            raise
        raise InputError("conf/bev", " ".join(str(err).split())) from None
    return dataclasses.replace(ctx, config=dataclasses.replace(ctx.config, lidar_stride=int(every)))


def input_frames(bag: Path, poses: PoseSeries, ctx, counts) -> Iterator[InputFrame]:
    """Each usable frame of the bag in bag order; `counts` (data.build.BuildCounts) counts
    the scans read and skipped (outside the poses' span, no camera frame near enough)."""
    from contextlib import closing

    from marstrav.data.build import segment_frames

    frames = segment_frames(bag_segment(bag), poses, _no_labels(), ctx, poses.child_frame_id, counts)
    with closing(frames):
        for meta, points, image, _label, _mask, pose in frames:
            scan_index = int(meta.frame_id.rsplit("/", 1)[1])
            yield InputFrame(scan_index, int(meta.stamp_ns), points, image, pose)
