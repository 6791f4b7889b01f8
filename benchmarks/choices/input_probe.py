"""Can the inputs predict the labels? A gradient-boosted probe on the dataset's own
frames, fitted on training routes and scored on validation routes only.

    .venv/bin/python benchmarks/choices/input_probe.py [--dataset data/dataset] [--every 3]

Per labelled BEV cell of every `--every`-th frame: point count, mean colour (r, g, b)
of the coloured points, height spread, and the same over 3 x 3 and 7 x 7 cell windows.
A HistGradientBoostingRegressor (absolute error) maps them to the label; the line
printed compares its validation MAE with the training mean's. Below 1: the inputs carry
label information a network could learn. Writes reports/benchmarks/input_probe.json.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
from scipy import ndimage
from sklearn.ensemble import HistGradientBoostingRegressor

from marstrav.data.shards import ShardedDataset
from marstrav.io.files import write_json


def cell_features(frame, grid: dict) -> tuple[np.ndarray, np.ndarray]:
    """(labelled cells, 15) features and their labels for one frame."""
    points, label, mask = np.asarray(frame.points), np.asarray(frame.label), np.asarray(frame.mask)
    nx, ny = label.shape
    i = np.floor((points[:, 0] - grid["x_min_m"]) / grid["cell_size_m"]).astype(int)
    j = np.floor((points[:, 1] - grid["y_min_m"]) / grid["cell_size_m"]).astype(int)
    inside = (i >= 0) & (i < nx) & (j >= 0) & (j < ny)
    points, flat = points[inside], (i * ny + j)[inside]
    count = np.bincount(flat, minlength=nx * ny).astype(float)
    coloured = points[:, 6] > 0.5
    n_coloured = np.bincount(flat[coloured], minlength=nx * ny).astype(float)
    layers = [count] + [
        np.bincount(flat[coloured], points[coloured, c], minlength=nx * ny) / np.maximum(n_coloured, 1)
        for c in (3, 4, 5)
    ]
    z_mean = np.bincount(flat, points[:, 2], minlength=nx * ny) / np.maximum(count, 1)
    z_sq = np.bincount(flat, points[:, 2] ** 2, minlength=nx * ny) / np.maximum(count, 1)
    layers.append(np.sqrt(np.maximum(z_sq - z_mean**2, 0)))
    cells = np.stack(layers, 1).reshape(nx, ny, -1)
    has = (n_coloured.reshape(nx, ny) > 0).astype(float)
    windows = [cells]
    for width in (3, 7):
        weight = ndimage.uniform_filter(has, width) + 1e-6
        windows.append(
            np.stack([ndimage.uniform_filter(cells[..., k] * has, width) / weight for k in range(cells.shape[-1])], -1)
        )
    return np.concatenate(windows, -1)[mask], label[mask]


def split_cells(dataset: Path, split: str, every: int) -> tuple[np.ndarray, np.ndarray]:
    frames = ShardedDataset(dataset, split)
    grid = frames.index["bev_grid"]
    parts = [cell_features(frames[k], grid) for k in range(0, len(frames), every)]
    return np.concatenate([p[0] for p in parts]), np.concatenate([p[1] for p in parts])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--dataset", type=Path, default=Path("data/dataset"))
    parser.add_argument("--every", type=int, default=3)
    parser.add_argument("--out", type=Path, default=Path("reports/benchmarks/input_probe.json"))
    args = parser.parse_args()
    x_train, y_train = split_cells(args.dataset, "train", args.every)
    x_val, y_val = split_cells(args.dataset, "val", args.every)
    pick = np.random.default_rng(0).choice(len(y_train), min(len(y_train), 300_000), replace=False)
    model = HistGradientBoostingRegressor(
        loss="absolute_error", max_iter=200, learning_rate=0.05, max_leaf_nodes=15, min_samples_leaf=200, random_state=0
    ).fit(x_train[pick], y_train[pick])
    probe = float(np.mean(np.abs(np.clip(model.predict(x_val), 0, 1) - y_val)))
    constant = float(np.mean(np.abs(y_val - y_train.mean())))
    result = {
        "val_probe_mae": probe,
        "val_constant_mae": constant,
        "ratio": probe / constant,
        "n_train_cells": int(len(y_train)),
        "n_val_cells": int(len(y_val)),
        "every": args.every,
    }
    print(f"validation MAE: probe {probe:.4f}, training-mean constant {constant:.4f}, ratio {probe / constant:.3f}")
    write_json(args.out, result)


if __name__ == "__main__":
    main()
