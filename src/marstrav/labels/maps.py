"""Label-map PNG: the TC cells of one drive, coloured by cost, over its trajectory."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from marstrav.figures import pyplot, save_png


def cell_squares_m(x_m, y_m, cell_size_m: float) -> np.ndarray:
    """Corners (N, 4, 2) of the square cells centred at (x_m, y_m), counter-clockwise."""
    half = 0.5 * cell_size_m
    corners = np.array([[-half, -half], [half, -half], [half, half], [-half, half]])
    centres = np.column_stack([np.asarray(x_m, float), np.asarray(y_m, float)])
    return centres[:, None, :] + corners[None, :, :]


def label_map_figure(x_m, y_m, tc, cell_size_m: float, trajectory_xy_m, title: str = "", tc_label: str = "TC"):
    """Figure of the cells (centres x_m, y_m, values tc) with the trajectory line on top."""
    from matplotlib.collections import PolyCollection

    plt = pyplot()
    fig, ax = plt.subplots(figsize=(7.5, 6.5), constrained_layout=True)
    squares = PolyCollection(cell_squares_m(x_m, y_m, cell_size_m), array=np.asarray(tc, float), cmap="viridis")
    ax.add_collection(squares)
    path = np.asarray(trajectory_xy_m, float).reshape(-1, 2)
    ax.plot(path[:, 0], path[:, 1], color="crimson", lw=0.8, label="trajectory")
    ax.plot(path[:1, 0], path[:1, 1], "o", color="crimson", ms=4, label="start")
    pad = cell_size_m
    every_x = np.concatenate([np.asarray(x_m, float), path[:, 0]])
    every_y = np.concatenate([np.asarray(y_m, float), path[:, 1]])
    ax.set_xlim(every_x.min() - pad, every_x.max() + pad)
    ax.set_ylim(every_y.min() - pad, every_y.max() + pad)
    ax.set_aspect("equal")
    fig.colorbar(squares, ax=ax, shrink=0.8, label=tc_label)
    ax.set_xlabel("x [m] (odometry frame)")
    ax.set_ylabel("y [m]")
    ax.legend(loc="best", fontsize="small")
    ax.set_title(title or f"{len(np.atleast_1d(tc))} TC cells of {cell_size_m} m")
    return fig


def save_label_map_png(
    path: str | Path, x_m, y_m, tc, cell_size_m: float, trajectory_xy_m, title: str = "", tc_label: str = "TC"
) -> Path:
    """Write `label_map_figure` as PNG atomically (temporary name, then rename)."""
    return save_png(label_map_figure(x_m, y_m, tc, cell_size_m, trajectory_xy_m, title, tc_label), path, dpi=110)
