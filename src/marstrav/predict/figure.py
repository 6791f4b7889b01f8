"""OUT/costmaps.png: a few predicted frames, one row each: camera, BEV points, costmap."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from marstrav.bev_grid import BevGrid
from marstrav.figures import pyplot, save_png

MAX_PLOTTED_POINTS = 20_000  # per panel: enough to see the cloud, quick to draw


def strip_positions(expected_frames: int, n_rows: int) -> set[int]:
    """Ordinals (0-based, among the predicted frames) of the frames the strip shows."""
    if expected_frames <= 0 or n_rows <= 0:
        return set()
    return {int(round(v)) for v in np.linspace(0, expected_frames - 1, min(n_rows, expected_frames))}


def save_costmap_strip(rows: Sequence[tuple], grid: BevGrid, path: str | Path, title: str = "") -> Path:
    """rows: (label, image (H, W, 3) uint8, points (n, 7), cost (nx, ny) in [0, 100] or NaN).

    BEV panels are drawn forward-up with the rover's left on the left (`marstrav.bev_grid`),
    over the grid's extent in base_link; unknown cells (-1) stay blank.
    """
    plt = pyplot()
    extent = (grid.y_max_m, grid.y_min_m, grid.x_min_m, grid.x_max_m)  # horizontal: +y left to -y right
    fig, axes = plt.subplots(len(rows), 3, figsize=(11, 3.4 * len(rows)), squeeze=False, constrained_layout=True)
    for row, (label, image, points, cost) in enumerate(rows):
        camera, cloud, costmap = axes[row]
        camera.imshow(image)
        camera.set_title(f"{label}: camera", fontsize=9)
        camera.axis("off")
        shown = points[:: max(1, len(points) // MAX_PLOTTED_POINTS)]
        colours = np.where(shown[:, 6:7] > 0, shown[:, 3:6], 0.6)  # uncoloured points grey
        cloud.scatter(shown[:, 1], shown[:, 0], s=1.5, c=np.clip(colours, 0, 1), linewidths=0)
        cloud.set_xlim(extent[0], extent[1])
        cloud.set_ylim(extent[2], extent[3])
        cloud.set_aspect("equal")
        cloud.set_facecolor("black")
        cloud.set_title(f"{label}: {len(points)} points (BEV)", fontsize=9)
        image_cost = costmap.imshow(cost[::-1, ::-1], vmin=0, vmax=100, cmap="magma", extent=extent)
        costmap.set_title(f"{label}: predicted cost", fontsize=9)
        for ax in (cloud, costmap):
            ax.set_xlabel("y [m] (left +)")
            ax.set_ylabel("x [m] (forward)")
        fig.colorbar(image_cost, ax=costmap, shrink=0.8, label="cost (100 TC)")
    if title:
        fig.suptitle(title, fontsize=10)
    return save_png(fig, path, dpi=80)
