"""Figure of predicted vs. label costmaps for a few frames (training's MLflow artifact)."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from marstrav.io.files import atomic_path


def save_costmap_figure(predicted: np.ndarray, label: np.ndarray, mask: np.ndarray,
                        titles: Sequence[str], extent_m: tuple[float, float, float, float],
                        path: str | Path) -> Path:
    """One row per frame: label (unlabelled cells blank), prediction, |error| on labels.

    Arrays are (F, nx, ny) on the BEV grid (axis 0 along x forward, axis 1 along y
    left); drawn forward-up with the rover's left on the left. `extent_m` is
    (x_min, x_max, y_min, y_max) of the grid in base_link.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    x_min, x_max, y_min, y_max = extent_m
    image_extent = (y_max, y_min, x_min, x_max)  # horizontal: +y left to -y right
    n_frames = len(predicted)
    fig, axes = plt.subplots(n_frames, 3, figsize=(10, 3.2 * n_frames), squeeze=False, constrained_layout=True)
    for row in range(n_frames):
        labelled = mask[row]
        error = np.where(labelled, np.abs(predicted[row] - label[row]), np.nan)
        mae = float(np.nanmean(error)) if labelled.any() else float("nan")
        panels = ((np.where(labelled, label[row], np.nan), "label"), (predicted[row], "predicted"),
                  (error, f"|error|, MAE {mae:.3f}"))
        for col, (values, name) in enumerate(panels):
            ax = axes[row, col]
            shown = ax.imshow(values[::-1, ::-1], vmin=0.0, vmax=1.0, cmap="magma", extent=image_extent)
            ax.set_title(f"{titles[row]}: {name}", fontsize=9)
            ax.set_xlabel("y [m] (left +)")
            ax.set_ylabel("x [m] (forward)")
        fig.colorbar(shown, ax=axes[row, :], shrink=0.8, label="traversability cost")
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=90, format="png")
    plt.close(fig)
    return Path(path)
