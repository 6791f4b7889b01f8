"""The labels stage: IMU traversability cost per 0.2 m cell of every bag, normalised on
the training routes, interpolated onto a fine grid with the sparse kernel.

    data/labels/tc_normalizer.json               fitted on training-route cells only
    data/labels/<terrain>/<route_id>/cells.csv   x, y, tc_raw, tc, n_samples (poses' frame)
    data/labels/<terrain>/<route_id>/tc_map.npz  BGK map of tc in the same frame as the
                                                 bag's poses (data/odometry/.../<source>/)
    reports/labels.json                          counts, normaliser, the poses used

Positions come from the odometry stage's poses (odometry.source) through a smoothing
spline (labels.pose_smoothing; `marstrav.odometry.smoothing`), so Delta s is not the
jitter of 10 Hz scan registration. How good the labels are is the label_quality
stage's question (reports/label_quality.json), the speed-invariance study included.
"""

from __future__ import annotations

import logging
import time
from pathlib import Path

import numpy as np
from hydra.utils import instantiate
from omegaconf import DictConfig

from marstrav.config_types import to_typed
from marstrav.io.bags import Topics
from marstrav.io.files import atomic_path, write_json
from marstrav.labels.bgk import BGKConfig, interpolate_tc_grid
from marstrav.configs.labels import LabelsConfig
from marstrav.labels.from_bag import label_bag, tc_cells_csv
from marstrav.labels.normalize import TCNormalizer
from marstrav.odometry import read_tum
from marstrav.odometry.stage import ok_segments

log = logging.getLogger(__name__)


def _topics(cfg: DictConfig) -> Topics:
    return instantiate(cfg.topics)  # conf/topics names its own _target_


def poses_for(cfg: DictConfig, terrain: str, route_id: str, source: str | None = None):
    """The poses the labels use (odometry.source), as written by the odometry stage."""
    source = source or cfg.odometry.source
    frame = cfg.odometry.world_frame if source == "kiss_icp" else "map"
    return read_tum(Path(cfg.paths.odometry) / terrain / source / f"{route_id}.tum", frame,
                    cfg.odometry.base_frame)


def label_all_bags(cfg: DictConfig, source: str | None = None,
                   bandwidth_s: float | None = None) -> dict[tuple[str, str], tuple[dict, object]]:
    """(terrain, route_id) -> (segment, BagLabels) for every OK bag, with the poses of
    `source` (default odometry.source) smoothed at `bandwidth_s` (default
    labels.pose_smoothing.bandwidth_s)."""
    from joblib import Parallel, delayed
    from tqdm import tqdm

    if bandwidth_s is None:
        bandwidth_s = float(cfg.labels.pose_smoothing.bandwidth_s)
    topics, out = _topics(cfg), {}
    tc_config = to_typed(cfg.labels, LabelsConfig, "labels")
    for terrain in cfg.terrains:
        bags_dir = Path(cfg.paths.bags) / terrain
        segments = ok_segments(bags_dir)
        # collect.n_jobs bags at once, as the odometry stage; results come back in order
        jobs = (delayed(label_bag)(bags_dir / seg["bag"], topics, tc_config,
                                   poses_for(cfg, terrain, seg["route_id"], source), bandwidth_s) for seg in segments)
        labelled = Parallel(n_jobs=int(cfg.collect.n_jobs), return_as="generator")(jobs)
        for seg, labels in zip(segments, tqdm(labelled, total=len(segments), desc=f"labels {terrain}", unit="bag")):
            out[(terrain, seg["route_id"])] = (seg, labels)
    return out


def fit_normalizer(labelled: dict, percentiles) -> TCNormalizer:
    """Min-max between percentiles of the training routes' cells only."""
    train = [labels.cells.tc_raw for seg, labels in labelled.values() if seg["split"] == "train"]
    return TCNormalizer.fit(np.concatenate(train), tuple(percentiles))


def write_bag_labels(folder: Path, labels, normalizer: TCNormalizer, bgk: BGKConfig) -> dict:
    """cells.csv and tc_map.npz of one bag; returns its labelled-area summary."""
    cells = labels.cells
    tc = normalizer.apply(cells.tc_raw)
    tc_map = interpolate_tc_grid(cells.ix, cells.iy, tc, cells.cell_size_m, bgk)
    folder.mkdir(parents=True, exist_ok=True)
    with atomic_path(folder / "cells.csv") as tmp:
        tmp.write_text(tc_cells_csv(cells, tc))
    with atomic_path(folder / "tc_map.npz") as tmp:
        with open(tmp, "wb") as handle:
            tc_map.save_npz(handle)
    return {"cells": int(len(cells)), "tc_mean": float(np.mean(tc)),
            "labelled_area_m2": float(tc_map.mask.sum() * bgk.resolution_m**2), **labels.report}


def run_labels_stage(cfg: DictConfig) -> dict:
    started = time.perf_counter()
    labelled = label_all_bags(cfg)
    normalizer = fit_normalizer(labelled, cfg.labels.normalize.percentiles)
    labels_dir = Path(cfg.paths.labels)
    normalizer.save(labels_dir / "tc_normalizer.json")
    bgk = to_typed(cfg.labels.bgk, BGKConfig, "labels.bgk")
    bags = {f"{terrain}/{route}": write_bag_labels(labels_dir / terrain / route, labels, normalizer, bgk)
            for (terrain, route), (_seg, labels) in labelled.items()}
    report = {"normalizer": {"lo": normalizer.lo, "hi": normalizer.hi,
                             "percentiles": list(normalizer.percentiles)},
              "poses": cfg.odometry.source, "pose_bandwidth_s": float(cfg.labels.pose_smoothing.bandwidth_s),
              "bags": bags}
    write_json(Path(cfg.paths.reports) / "labels.json", report)
    write_json(labels_metrics_path(cfg), {"duration_s": round(time.perf_counter() - started, 2), "bags": len(bags),
                                          "cells": sum(b["cells"] for b in bags.values())})
    return report


def labels_metrics_path(cfg: DictConfig) -> Path:
    """reports/metrics/labels.json: the stage's duration, bag and cell counts."""
    return Path(cfg.paths.reports) / "metrics" / "labels.json"
