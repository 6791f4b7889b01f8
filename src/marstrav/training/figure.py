"""Figure of predicted vs. label costmaps for a few validation frames (training's MLflow artifact)."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
import torch

from marstrav.data.datamodule import CostmapDataModule, collate_frames
from marstrav.figures import pyplot, save_png
from marstrav.models.checkpoint import load_network_weights


def save_costmap_figure(
    predicted: np.ndarray,
    label: np.ndarray,
    mask: np.ndarray,
    titles: Sequence[str],
    extent_m: tuple[float, float, float, float],
    path: str | Path,
) -> Path:
    """One row per frame: label (unlabelled cells blank), prediction, |error| on labels.

    Arrays are (F, nx, ny) on the BEV grid (axis 0 along x forward, axis 1 along y
    left); drawn forward-up with the rover's left on the left. `extent_m` is
    (x_min, x_max, y_min, y_max) of the grid in base_link.
    """
    plt = pyplot()

    x_min, x_max, y_min, y_max = extent_m
    image_extent = (y_max, y_min, x_min, x_max)  # horizontal: +y left to -y right
    n_frames = len(predicted)
    fig, axes = plt.subplots(n_frames, 3, figsize=(10, 3.2 * n_frames), squeeze=False, constrained_layout=True)
    for row in range(n_frames):
        labelled = mask[row]
        error = np.where(labelled, np.abs(predicted[row] - label[row]), np.nan)
        mae = float(np.nanmean(error)) if labelled.any() else float("nan")
        panels = (
            (np.where(labelled, label[row], np.nan), "label"),
            (predicted[row], "predicted"),
            (error, f"|error|, MAE {mae:.3f}"),
        )
        for col, (values, name) in enumerate(panels):
            ax = axes[row, col]
            shown = ax.imshow(values[::-1, ::-1], vmin=0.0, vmax=1.0, cmap="magma", extent=image_extent)
            ax.set_title(f"{titles[row]}: {name}", fontsize=9)
            ax.set_xlabel("y [m] (left +)")
            ax.set_ylabel("x [m] (forward)")
        fig.colorbar(shown, ax=axes[row, :], shrink=0.8, label="traversability cost")
    return save_png(fig, path, dpi=90)


@torch.no_grad()
def save_validation_costmaps(
    module, datamodule: CostmapDataModule, best_checkpoint: str, n_frames: int, path: Path
) -> Path:
    """The first `n_frames` validation frames predicted by `best_checkpoint`'s weights
    (the module's own where there is none)."""
    network = module.network.cpu()
    if best_checkpoint:
        load_network_weights(network, best_checkpoint)
    network.eval()
    samples = datamodule.splits["val"]
    n = min(n_frames, len(samples))
    batch = collate_frames([samples[i] for i in range(n)])
    predicted = module(batch)
    grid = samples.frames.grid
    titles = [samples.frames.frames[i]["frame_id"] for i in range(n)]
    return save_costmap_figure(
        predicted.numpy(),
        batch.label.numpy(),
        batch.mask.numpy(),
        titles,
        (grid.x_min_m, grid.x_max_m, grid.y_min_m, grid.y_max_m),
        path,
    )
