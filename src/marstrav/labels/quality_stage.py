"""The label_quality stage: do the labels repeat, measure terrain, and can the inputs see them?

    reports/label_quality.json          per label variant (`default`: the labels the model
                                        learns from, data/labels): the figures of
                                        `marstrav.labels.quality`, and for `default` the
                                        dataset's observed fraction and the speed study
    reports/figures/label_quality.png   cross-drive agreement, TC against curvature, oracle

Variants (`label_quality.variants`) relabel the same bags in memory with other poses
(`source`) or smoothing (`bandwidth_s`), so a user sees what each choice buys. Cells
come to the map frame for the DTM features through the route's planned start pose,
where the rover is placed and where the odometry frame has its origin and zero yaw.
"""

from __future__ import annotations

import csv
import logging
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from omegaconf import DictConfig, OmegaConf

from marstrav.config_types import to_typed
from marstrav.configs.labels import LabelsConfig
from marstrav.io.files import write_json
from marstrav.io.manifest import Segment, ok_segments
from marstrav.labels import quality as q
from marstrav.labels.bgk import BGKConfig, TCMap, interpolate_tc_grid
from marstrav.layout import Layout
from marstrav.odometry.smoothing import positions_at
from marstrav.odometry.stored import stored_poses

log = logging.getLogger(__name__)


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


def smoothed_at_cells(bag: BagCells) -> np.ndarray:
    """The bag's BGK map at its own labelled cells: the label as the network sees it."""
    return q.sample_map(bag.tc_map, bag.xy_m[:, 0], bag.xy_m[:, 1])


def variant_quality(
    bags: list[BagCells], features: dict[str, TerrainFeatures], in_map_frame: bool, cell_size_m: float, seed: int
) -> tuple[dict, dict]:
    """The JSON figures of one variant, and the arrays its figure panel draws."""
    train = [b for b in bags if b.segment.split == "train"]
    test = [b for b in bags if b.segment.split == "test"]
    constant = float(np.mean(np.concatenate([b.tc for b in train])))
    routes: dict[str, list[TCMap]] = {}
    for b in test:
        routes.setdefault(f"{b.terrain}/{b.segment.base_route_id}", []).append(b.tc_map)
    pairs = q.pooled_pairs(list(routes.values()), cell_size_m)
    curvature = np.concatenate([q.curvature_at(b.xy_m, *q.path_curvature_per_m(b.path_xy_m)) for b in bags])
    tc_all = np.concatenate([b.tc for b in bags])
    x_train = np.concatenate([cell_features_of(b, features[b.terrain], in_map_frame) for b in train])
    x_test = np.concatenate([cell_features_of(b, features[b.terrain], in_map_frame) for b in test])
    oracle = q.oracle_errors(
        x_train, np.concatenate([b.tc for b in train]), x_test, np.concatenate([b.tc for b in test]), seed
    )
    # The same regression on the BGK-smoothed labels, which the network learns and is scored on.
    smoothed = q.oracle_errors(
        x_train,
        np.concatenate([smoothed_at_cells(b) for b in train]),
        x_test,
        np.concatenate([smoothed_at_cells(b) for b in test]),
        seed,
    )
    oracle.update(
        oracle_smoothed_mae=smoothed["oracle_mae"], oracle_smoothed_constant_mae=smoothed["oracle_constant_mae"]
    )
    report = {
        **q.cross_drive_errors(pairs, constant),
        "curvature_spearman": q._finite_or_none(q.spearman_r(curvature, tc_all)),
        **oracle,
        "training_mean_tc": constant,
        "n_labelled_cells": int(len(tc_all)),
    }
    return report, {"pairs": pairs, "curvature": curvature, "tc": tc_all}


def observed_fraction(cfg: DictConfig) -> float | None:
    """Labelled BEV cells of the dataset's frames holding an input point (dataset stage)."""
    import json

    path = Path(cfg.dataset.metrics_path)
    return json.loads(path.read_text()).get("observed_fraction") if path.is_file() else None


def speed_study(cfg: DictConfig) -> dict:
    """The paper's speed-invariance claim on the test routes, with the labels' own poses."""
    from marstrav.labels.all_bags import bag_topics_of
    from marstrav.labels.speed_invariance import Drive, speed_invariance

    topics, studies, layout = bag_topics_of(cfg), {}, Layout.from_paths(cfg.paths)
    bandwidth = float(cfg.labels.pose_smoothing.bandwidth_s)
    for terrain in cfg.terrains:
        by_route: dict[str, list[Segment]] = {}
        for seg in ok_segments(layout.manifest(terrain)):
            if seg.split == "test":
                by_route.setdefault(seg.base_route_id, []).append(seg)
        for base, segs in sorted(by_route.items()):
            if len({s.speed_mps for s in segs}) < 2:
                continue
            drives = [
                Drive(s.speed_mps, layout.bag(terrain, s.bag), stored_poses(cfg, terrain, s.route_id))
                for s in sorted(segs, key=lambda s: s.speed_mps)
            ]
            studies[f"{terrain}/{base}"] = speed_invariance(
                drives, topics, to_typed(cfg.labels, LabelsConfig, "labels"), bandwidth
            )
    summary = {}
    for domain in ("spatial", "time"):
        r = [s[domain]["mean_pearson_r"] for s in studies.values() if s[domain]["mean_pearson_r"] is not None]
        summary[domain] = {"mean_pearson_r": float(np.mean(r)) if r else None, "routes": len(r)}
    return {"poses": cfg.odometry.source, "pose_bandwidth_s": bandwidth, "summary": summary, "routes": studies}


def run_label_quality_stage(cfg: DictConfig) -> dict:
    from marstrav.labels.quality_figure import save_label_quality_figure

    started = time.perf_counter()
    features = terrain_features(cfg)
    cell_size = float(cfg.labels.cell_size_m)
    seed = int(cfg.seed)
    report, panels = {}, {}
    default_in_map = cfg.odometry.source == "ground_truth"
    report["default"], panels["default"] = variant_quality(
        stored_labels(cfg), features, default_in_map, cell_size, seed
    )
    report["default"].update(
        poses=cfg.odometry.source,
        pose_bandwidth_s=float(cfg.labels.pose_smoothing.bandwidth_s),
        observed_fraction=observed_fraction(cfg),
    )
    for name, variant in (cfg.label_quality.variants or {}).items():
        log.info("label variant %s: %s poses, bandwidth %.2f s", name, variant.source, variant.bandwidth_s)
        bags = relabelled(cfg, variant.source, float(variant.bandwidth_s))
        report[name], panels[name] = variant_quality(bags, features, variant.source == "ground_truth", cell_size, seed)
        report[name].update(poses=variant.source, pose_bandwidth_s=float(variant.bandwidth_s))
    report["speed_invariance"] = speed_study(cfg)
    report["targets"] = dict(OmegaConf.to_container(cfg.label_quality.targets))
    layout = Layout.from_paths(cfg.paths)
    write_json(layout.report("label_quality"), report)
    save_label_quality_figure(report, panels, layout.figure("label_quality"))
    write_json(
        layout.metrics("label_quality"),
        {
            "duration_s": round(time.perf_counter() - started, 2),
            **{
                k: report["default"][k]
                for k in (
                    "cross_drive_mae",
                    "constant_mae",
                    "curvature_spearman",
                    "oracle_mae",
                    "oracle_constant_mae",
                    "oracle_smoothed_mae",
                    "oracle_smoothed_constant_mae",
                    "observed_fraction",
                )
            },
        },
    )
    return report
