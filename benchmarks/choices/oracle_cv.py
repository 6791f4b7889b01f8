"""The label-quality oracle's choices by grouped cross-validation on TRAINING routes only.

    .venv/bin/python benchmarks/choices/oracle_cv.py [trial ...]

Run it in a checkout where `make repro` has finished (it reads data/labels, the terrains
and the odometry through params.yaml). The oracle of reports/label_quality.json is
fitted on training routes and scored on the test strip; choosing its features or model
by that score would tune on the test routes. This script scores each candidate by
5-fold cross-validation over the training bags, folds grouped by base route (both
speeds of a route in one fold), as MAE / the training-fold mean's MAE, and writes
reports/benchmarks/oracle_cv.json. On the default run (session 13): current features
and GBR 0.742, a smaller GBR 0.746, a larger 0.748, the cell's own features alone 0.769,
finer path offsets aggregated by max/mean 0.764; the test strip reads 0.849.
"""

from __future__ import annotations

import sys

import numpy as np
from omegaconf import OmegaConf
from sklearn.ensemble import HistGradientBoostingRegressor
from sklearn.model_selection import GroupKFold

from marstrav.io.files import write_json
from marstrav.labels import quality as q
from marstrav.labels import quality_stage as qs
from marstrav.layout import Layout

BASE_GBR = {"max_iter": 200, "learning_rate": 0.05, "max_leaf_nodes": 15, "min_samples_leaf": 40}  # quality.py's
DEFAULT_OFFSETS = (0.0, *q.PATH_OFFSETS_M)
FINE_OFFSETS = tuple(sorted({round(v, 2) for v in np.arange(-0.2, 0.65, 0.05)} | {0.0}))
TRIALS = {  # name: (base offsets along the path, how their wheel features combine, GBR settings)
    "current": (DEFAULT_OFFSETS, "concat", BASE_GBR),
    "cell_only": ((0.0,), "concat", BASE_GBR),
    "fine_offsets_max_mean": (FINE_OFFSETS, "max_mean", BASE_GBR),
    "larger_gbr": (
        DEFAULT_OFFSETS,
        "concat",
        {"max_iter": 400, "learning_rate": 0.03, "max_leaf_nodes": 31, "min_samples_leaf": 20},
    ),
    "smaller_gbr": (
        DEFAULT_OFFSETS,
        "concat",
        {"max_iter": 300, "learning_rate": 0.03, "max_leaf_nodes": 7, "min_samples_leaf": 80},
    ),
}


def bag_features(bag, features, offsets, combine: str) -> np.ndarray:
    """quality_stage.cell_features_of with the wheel features at `offsets`, concatenated or as max/mean."""
    f = features[bag.terrain]
    start_xy, start_yaw = f.starts[bag.segment.route_id]
    xy, path = qs.to_map_frame(bag.xy_m, start_xy, start_yaw), qs.to_map_frame(bag.path_xy_m, start_xy, start_yaw)
    to_rowcol = f.product.xy_to_rowcol
    at_cell = q.features_at(f.rasters, to_rowcol(xy[:, 0], xy[:, 1]))
    yaw = q.heading_along_path(xy, path)
    under = [
        q.wheel_features(
            f.rasters, f.product.elevation_m, to_rowcol, q.along_heading_m(xy, yaw, b), yaw, f.wheelbase_m, f.track_m
        )
        for b in offsets
    ]
    if combine == "concat":
        return np.column_stack([at_cell, *under])
    stack = np.stack(under)
    return np.column_stack([at_cell, under[offsets.index(0.0)], stack.max(0), stack.mean(0)])


def grouped_cv_ratio(x, y, groups, gbr: dict, n_splits: int = 5, seed: int = 0) -> float:
    """Pooled MAE of the out-of-fold predictions over the pooled MAE of each fold's training mean."""
    ok = np.isfinite(x).all(1)
    x, y, groups = x[ok], y[ok], groups[ok]
    model_err = constant_err = 0.0
    for train, held in GroupKFold(n_splits).split(x, y, groups):
        model = HistGradientBoostingRegressor(loss="absolute_error", random_state=seed, **gbr).fit(x[train], y[train])
        model_err += float(np.abs(np.clip(model.predict(x[held]), 0, 1) - y[held]).sum())
        constant_err += float(np.abs(y[held] - y[train].mean()).sum())
    return model_err / constant_err


def main(trials: list[str]) -> dict:
    cfg = OmegaConf.load("params.yaml")
    features = qs.terrain_features(cfg)
    train = [b for b in qs.stored_labels(cfg) if b.segment.split == "train"]
    y = np.concatenate([b.tc for b in train])
    names = sorted({b.segment.base_route_id for b in train})
    groups = np.concatenate([np.full(len(b.tc), names.index(b.segment.base_route_id)) for b in train])
    out = {"training_bags": len(train), "cells": int(len(y)), "cv_ratio": {}}
    for name in trials:
        offsets, combine, gbr = TRIALS[name]
        x = np.concatenate([bag_features(b, features, offsets, combine) for b in train])
        out["cv_ratio"][name] = round(grouped_cv_ratio(x, y, groups, gbr, seed=int(cfg.seed)), 4)
        print(f"{name:24s} {out['cv_ratio'][name]:.4f}  ({x.shape[1]} features)", flush=True)
    write_json(Layout.from_paths(cfg.paths).benchmark("oracle_cv.json"), out)
    return out


if __name__ == "__main__":
    main(sys.argv[1:] or list(TRIALS))
