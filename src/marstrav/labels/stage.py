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
from omegaconf import DictConfig

from marstrav.config_types import to_typed
from marstrav.io.files import atomic_path, write_json
from marstrav.labels.all_bags import fit_normalizer, label_all_bags
from marstrav.labels.bgk import BGKConfig, interpolate_tc_grid
from marstrav.labels.from_bag import tc_cells_csv
from marstrav.labels.normalize import TCNormalizer
from marstrav.layout import Layout

log = logging.getLogger(__name__)


def write_bag_labels(cells_path: Path, tc_map_path: Path, labels, normalizer: TCNormalizer, bgk: BGKConfig) -> dict:
    """cells.csv and tc_map.npz of one bag; returns its labelled-area summary."""
    cells = labels.cells
    tc = normalizer.apply(cells.tc_raw)
    tc_map = interpolate_tc_grid(cells.ix, cells.iy, tc, cells.cell_size_m, bgk)
    with atomic_path(cells_path) as tmp:
        tmp.write_text(tc_cells_csv(cells, tc))
    with atomic_path(tc_map_path) as tmp:
        with open(tmp, "wb") as handle:
            tc_map.save_npz(handle)
    return {
        "cells": int(len(cells)),
        "tc_mean": float(np.mean(tc)),
        "labelled_area_m2": float(tc_map.mask.sum() * bgk.resolution_m**2),
        **labels.report,
    }


def run_labels_stage(cfg: DictConfig) -> dict:
    started = time.perf_counter()
    labelled = label_all_bags(cfg)
    normalizer = fit_normalizer(labelled, cfg.labels.normalize.percentiles)
    layout = Layout.from_paths(cfg.paths)
    normalizer.save(layout.tc_normalizer)
    bgk = to_typed(cfg.labels.bgk, BGKConfig, "labels.bgk")
    bags = {
        f"{terrain}/{route}": write_bag_labels(
            layout.label_cells(terrain, route), layout.tc_map(terrain, route), labels, normalizer, bgk
        )
        for (terrain, route), (_seg, labels) in labelled.items()
    }
    report = {
        "normalizer": {"lo": normalizer.lo, "hi": normalizer.hi, "percentiles": list(normalizer.percentiles)},
        "poses": cfg.odometry.source,
        "pose_bandwidth_s": float(cfg.labels.pose_smoothing.bandwidth_s),
        "bags": bags,
    }
    write_json(layout.report("labels"), report)
    write_json(
        layout.metrics("labels"),
        {
            "duration_s": round(time.perf_counter() - started, 2),
            "bags": len(bags),
            "cells": sum(b["cells"] for b in bags.values()),
        },
    )
    return report
