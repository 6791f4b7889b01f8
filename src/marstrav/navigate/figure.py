"""The navigation figure (issue #15): where each costmap source's drive went, pair by pair.

One row per terrain, one panel per start-goal pair (the first pairs in sorted pair_id
order): the terrain's hillshade tinted by terrain unit, cropped to the pair's paths,
with every source's ground-truth path (map frame, the DTM's local frame; see
`marstrav.terrain.product`), failed drives dashed.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from marstrav.figures import pyplot, save_png
from marstrav.terrain.figure import hillshade
from marstrav.terrain.product import TERRAIN_UNITS, TerrainProduct

from .report import ordered_sources
from .results import DriveRecord

UNIT_TINT = 0.35  # share of a unit's colour in a pixel: units readable, relief still visible
SHADE_FLOOR = 0.4  # hillshade lifted to [0.4, 1]: flat ground (0.5 at 30 deg sun) is not dark grey
PANEL_IN = 4.2  # panel edge, inches
LEGEND_IN = 0.8  # room for the figure legend and title


def crop_box_m(
    points_xy_m: np.ndarray, margin_m: float, extent_m: tuple[float, float]
) -> tuple[float, float, float, float]:
    """(x_min, x_max, y_min, y_max): the points' bounding box grown by margin_m, squared, inside the DTM.

    Squared about its centre (the shorter side grows) so panels share one scale per
    axis; then clipped to the DTM, whose centre is the origin (`extent_m` = width, height).
    """
    points = np.asarray(points_xy_m, dtype=float).reshape(-1, 2)
    (x0, y0), (x1, y1) = points.min(axis=0) - margin_m, points.max(axis=0) + margin_m
    half = max(x1 - x0, y1 - y0) / 2
    cx, cy = (x0 + x1) / 2, (y0 + y1) / 2
    width, height = extent_m
    return (
        float(max(cx - half, -width / 2)),
        float(min(cx + half, width / 2)),
        float(max(cy - half, -height / 2)),
        float(min(cy + half, height / 2)),
    )


def pixel_window(
    box_m: tuple[float, float, float, float], shape: tuple[int, int], resolution_m: float
) -> tuple[slice, slice, tuple[float, float, float, float]]:
    """(rows, cols, extent): the grid cells covering `box_m` and the extent in metres they span.

    Column c spans x in [(c - cols/2) res, (c + 1 - cols/2) res]; row 0 is the northern
    edge, so row r spans y down from (rows/2 - r) res (`TerrainProduct`'s frame).
    """
    x0, x1, y0, y1 = box_m
    rows, cols = shape
    col0 = max(0, math.floor(x0 / resolution_m + cols / 2))
    col1 = min(cols, math.ceil(x1 / resolution_m + cols / 2))
    row0 = max(0, math.floor(rows / 2 - y1 / resolution_m))
    row1 = min(rows, math.ceil(rows / 2 - y0 / resolution_m))
    extent = (
        (col0 - cols / 2) * resolution_m,
        (col1 - cols / 2) * resolution_m,
        (rows / 2 - row1) * resolution_m,
        (rows / 2 - row0) * resolution_m,
    )
    return slice(row0, row1), slice(col0, col1), extent


def tinted_hillshade(shade: np.ndarray, classes: np.ndarray, colours: np.ndarray, tint: float) -> np.ndarray:
    """(H, W, 3) in [0, 1]: the shade times a blend of white and each cell's unit colour."""
    return shade[..., None] * ((1.0 - tint) + tint * np.asarray(colours, dtype=float)[classes])


def _pair_drives(drives: Sequence[DriveRecord]) -> dict[tuple[str, str], list[DriveRecord]]:
    out: dict[tuple[str, str], list[DriveRecord]] = {}
    for d in drives:
        out.setdefault((d.terrain, d.pair_id), []).append(d)
    return out


def _path(d: DriveRecord) -> np.ndarray:
    return np.asarray(d.path_xy_m, dtype=float).reshape(-1, 2)


def _draw_pair(ax, product: TerrainProduct, image: np.ndarray, drives, colours: dict, margin_m: float) -> None:
    first = drives[0]
    points = np.vstack([[first.start_xy_m, first.goal_xy_m], *(_path(d) for d in drives)])
    box = crop_box_m(points, margin_m, product.extent_m)
    rows, cols, extent = pixel_window(box, product.shape, product.resolution_m)
    ax.imshow(image[rows, cols], extent=extent, interpolation="nearest")
    order = ordered_sources(d.source for d in drives)
    for d in sorted(drives, key=lambda d: order.index(d.source)):
        path = _path(d)
        ax.plot(path[:, 0], path[:, 1], color=colours[d.source], lw=1.6, ls="-" if d.success else "--")
    ax.plot(*first.start_xy_m, "o", ms=8, mfc="white", mec="black")
    ax.plot(*first.goal_xy_m, "*", ms=13, mfc="gold", mec="black")
    ax.set_xlim(box[0], box[1])
    ax.set_ylim(box[2], box[3])
    ax.set_aspect("equal")
    ax.set_title(f"{first.pair_id}, {first.straight_line_m:.0f} m apart", fontsize=9)
    ax.set_xlabel("x east [m]")


def _legend_handles(plt, colours: dict, unit_colours: np.ndarray) -> list:
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    handles = [Line2D([], [], color=c, lw=1.6, label=s) for s, c in colours.items()]
    handles += [
        Line2D([], [], color="grey", lw=1.6, ls="--", label="failed drive"),
        Line2D([], [], ls="", marker="o", ms=8, mfc="white", mec="black", label="start"),
        Line2D([], [], ls="", marker="*", ms=13, mfc="gold", mec="black", label="goal"),
    ]
    flat = SHADE_FLOOR + (1.0 - SHADE_FLOOR) * 0.5  # flat ground's shade: swatches as the map shows them
    tints = flat * ((1.0 - UNIT_TINT) + UNIT_TINT * unit_colours)
    handles += [Patch(color=tints[i], label=unit) for i, unit in enumerate(TERRAIN_UNITS)]
    return handles


def save_navigation_figure(
    drives: Sequence[DriveRecord],
    terrains: Mapping[str, TerrainProduct],
    path: str | Path,
    max_pairs_per_terrain: int = 3,
    margin_m: float = 3.0,
) -> Path:
    """The figure as a PNG; ValueError without drives or with a drive on a terrain not in `terrains`."""
    if not drives:
        raise ValueError("navigation figure: no drive records")
    if max_pairs_per_terrain < 1:
        raise ValueError(f"navigation figure: max_pairs_per_terrain must be >= 1, got {max_pairs_per_terrain}")
    names = sorted({d.terrain for d in drives})
    missing = [t for t in names if t not in terrains]
    if missing:
        raise ValueError(f"navigation figure: no terrain product for {missing}")
    pairs = _pair_drives(drives)
    shown = {t: sorted(p for terrain, p in pairs if terrain == t)[:max_pairs_per_terrain] for t in names}

    plt = pyplot()
    n_cols = max(len(p) for p in shown.values())
    fig, axes = plt.subplots(
        len(names),
        n_cols,
        figsize=(PANEL_IN * n_cols, PANEL_IN * len(names) + LEGEND_IN),
        squeeze=False,
        constrained_layout=True,
    )
    line_colours = plt.get_cmap("Set1").colors  # saturated: paths stand out on the pale tints
    sources = ordered_sources(d.source for d in drives)
    colours = {s: line_colours[i % len(line_colours)] for i, s in enumerate(sources)}
    unit_colours = np.array(plt.get_cmap("tab10", len(TERRAIN_UNITS)).colors)[:, :3]  # the terrain figure's
    for row, name in enumerate(names):
        product = terrains[name]
        shade = SHADE_FLOOR + (1.0 - SHADE_FLOOR) * hillshade(product.elevation_m, product.resolution_m)
        image = tinted_hillshade(shade, product.classes, unit_colours, UNIT_TINT)
        for col, pair_id in enumerate(shown[name]):
            _draw_pair(axes[row][col], product, image, pairs[(name, pair_id)], colours, margin_m)
        axes[row][0].set_ylabel(f"{name}\ny north [m]")
        for ax in axes[row][len(shown[name]) :]:
            ax.axis("off")
    # a one-column figure is one panel wide: fewer legend columns and a wrapped title fit it
    legend_cols = min(6, 3 * n_cols)
    fig.legend(
        handles=_legend_handles(plt, colours, unit_colours), loc="outside lower center", ncols=legend_cols, fontsize=8
    )
    title = "Closed-loop drives per costmap source"
    subtitle = f"first {max_pairs_per_terrain} pairs per terrain"
    fig.suptitle(
        f"{title} ({subtitle})" if n_cols > 1 else f"{title}\n({subtitle})", fontsize=10 if n_cols == 1 else None
    )
    return save_png(fig, path, dpi=110)
