"""The label-quality study's inputs: each bag's labelled cells and the true-DTM features under them.

The label_quality stage (`marstrav.labels.quality_stage`) scores them; the navigation
oracle (`marstrav.navigate.oracle`) fits its cost raster on them.
"""

from __future__ import annotations

import csv
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from omegaconf import DictConfig

from marstrav.config_types import to_typed
from marstrav.io.manifest import Segment, ok_segments
from marstrav.labels import quality as q
from marstrav.labels.bgk import BGKConfig, TCMap, interpolate_tc_grid
from marstrav.layout import Layout
from marstrav.odometry.smoothing import positions_at
from marstrav.odometry.stored import stored_poses


@dataclass
class BagCells:
    """One bag's labelled cells (normalised TC) and the path the labels were placed on."""

    terrain: str
    segment: Segment
    xy_m: np.ndarray  # (n, 2) cell centres in the poses' frame
    tc: np.ndarray  # (n,) normalised
    path_xy_m: np.ndarray  # (m, 2) the positions the labels used
    tc_map: TCMap = field(repr=False)  # the BGK label map


def _route_starts(plan_path: Path) -> dict[str, tuple[np.ndarray, float]]:
    from marstrav.sim.routes import RoutePlan

    plan = RoutePlan.from_json(plan_path)
    return {
        r.route_id: (np.asarray(r.waypoints_xy_m[0], dtype=np.float64), float(r.start_yaw_rad)) for r in plan.routes
    }


def to_map_frame(xy_m: np.ndarray, start_xy_m: np.ndarray, start_yaw_rad: float) -> np.ndarray:
    """Odometry-frame points to the map frame: rotate by the start yaw, move to the start."""
    c, s = np.cos(start_yaw_rad), np.sin(start_yaw_rad)
    return np.asarray(xy_m) @ np.array([[c, s], [-s, c]]) + start_xy_m


def _path_of(poses, bandwidth_s: float) -> np.ndarray:
    dense = np.arange(poses.stamp_ns[0], poses.stamp_ns[-1], 20_000_000, dtype=np.int64)  # 50 Hz
    return positions_at(poses, dense, bandwidth_s)[:, :2]


# ---- the labels of one variant ------------------------------------------------------


def stored_labels(cfg: DictConfig) -> list[BagCells]:
    """The labels stage's own output: what the model learns from."""
    from marstrav.labels.from_bag import valid_poses

    out, layout = [], Layout.from_paths(cfg.paths)
    bandwidth = float(cfg.labels.pose_smoothing.bandwidth_s)
    for terrain in cfg.terrains:
        for seg in ok_segments(layout.manifest(terrain)):
            with open(layout.label_cells(terrain, seg.route_id)) as handle:
                rows = list(csv.DictReader(handle))
            xy = np.array([[float(r["x"]), float(r["y"])] for r in rows]).reshape(-1, 2)
            tc = np.array([float(r["tc"]) for r in rows])
            poses = valid_poses(stored_poses(cfg, terrain, seg.route_id))[0]
            tc_map = TCMap.load_npz(layout.tc_map(terrain, seg.route_id))
            out.append(BagCells(terrain, seg, xy, tc, _path_of(poses, bandwidth), tc_map))
    return out


def relabelled(cfg: DictConfig, source: str, bandwidth_s: float) -> list[BagCells]:
    """All bags labelled afresh with other poses or smoothing, normalised on their own
    training cells (as the labels stage would)."""
    from marstrav.labels.all_bags import fit_normalizer, label_all_bags
    from marstrav.labels.from_bag import valid_poses

    labelled = label_all_bags(cfg, source, bandwidth_s)
    normalizer = fit_normalizer(labelled, cfg.labels.normalize.percentiles)
    bgk = to_typed(cfg.labels.bgk, BGKConfig, "labels.bgk")
    out = []
    for (terrain, route), (seg, labels) in labelled.items():
        cells = labels.cells
        tc = normalizer.apply(cells.tc_raw)
        tc_map = interpolate_tc_grid(cells.ix, cells.iy, tc, cells.cell_size_m, bgk)
        path = _path_of(valid_poses(stored_poses(cfg, terrain, route, source))[0], bandwidth_s)
        out.append(BagCells(terrain, seg, np.column_stack([cells.x_m, cells.y_m]), tc, path, tc_map))
    return out


# ---- the figures of one variant -----------------------------------------------------


@dataclass
class TerrainFeatures:
    rasters: np.ndarray
    names: list[str]
    product: object
    starts: dict
    wheelbase_m: float
    track_m: float


def terrain_features(cfg: DictConfig) -> dict[str, TerrainFeatures]:
    from marstrav.terrain.dtm import read_terrain

    out, layout = {}, Layout.from_paths(cfg.paths)
    wheels = cfg.rover.wheels
    for terrain in cfg.terrains:
        product = read_terrain(layout.terrain_dir(terrain))
        rasters, names = q.dtm_feature_rasters(product.elevation_m, product.resolution_m)
        out[terrain] = TerrainFeatures(
            rasters,
            names,
            product,
            _route_starts(layout.routes_plan(terrain)),
            float(wheels.wheelbase_m),
            float(wheels.track_m),
        )
    return out


def cell_features_of(bag: BagCells, features: TerrainFeatures, in_map_frame: bool) -> np.ndarray:
    """`quality.cell_features` of a bag's labelled cells at the driven heading (the path's,
    at the nearest path point), in the map frame."""
    xy, path = bag.xy_m, bag.path_xy_m
    if not in_map_frame:
        start_xy, start_yaw = features.starts[bag.segment.route_id]
        xy, path = to_map_frame(xy, start_xy, start_yaw), to_map_frame(path, start_xy, start_yaw)
    return q.cell_features(
        features.rasters,
        features.product.elevation_m,
        features.product.xy_to_rowcol,
        xy,
        q.heading_along_path(xy, path),
        features.wheelbase_m,
        features.track_m,
    )
