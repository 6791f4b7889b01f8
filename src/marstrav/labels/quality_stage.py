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

import logging
import time
from pathlib import Path

import numpy as np
from omegaconf import DictConfig, OmegaConf

from marstrav.config_types import to_typed
from marstrav.configs.labels import LabelsConfig
from marstrav.io.files import write_json
from marstrav.io.manifest import Segment, ok_segments
from marstrav.labels import quality as q
from marstrav.labels.bgk import TCMap
from marstrav.labels.quality_inputs import (  # noqa: F401 - re-exported
    BagCells,
    TerrainFeatures,
    _path_of,
    _route_starts,
    cell_features_of,
    relabelled,
    stored_labels,
    terrain_features,
    to_map_frame,
)
from marstrav.layout import Layout
from marstrav.odometry.stored import stored_poses

log = logging.getLogger(__name__)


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
