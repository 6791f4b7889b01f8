"""Top views of estimated trajectories against ground truth, as PNGs."""

from __future__ import annotations

from pathlib import Path

from marstrav.figures import save_png
from marstrav.io.bags import PoseSeries

from .metrics import anchored_to_first_pose


def draw_trajectory_xy(axes, estimated: PoseSeries, ground_truth: PoseSeries | None = None, title: str = "") -> None:
    """x-y of both trajectories on `axes`. With ground truth, the estimate is drawn
    anchored at the first ground-truth pose (as the drift is measured), so the gap at the
    end is the accumulated drift."""
    shown = estimated
    if ground_truth is not None:
        shown = anchored_to_first_pose(estimated, ground_truth)
        axes.plot(*ground_truth.position[:, :2].T, color="black", lw=1.5, label="ground truth")
    axes.plot(*shown.position[:, :2].T, color="tab:red", lw=1.2, ls="--", label="estimate")
    axes.plot(*shown.position[0, :2], "o", color="tab:green", label="start")
    axes.set_aspect("equal", adjustable="datalim")
    axes.set_xlabel(f"x [m] ({shown.frame_id})")
    axes.set_ylabel("y [m]")
    axes.grid(alpha=0.3)
    axes.legend(loc="best", fontsize=8)
    axes.set_title(title or "trajectory, top view", fontsize=10)


def _figure(figsize):
    # Figure + Agg canvas: no pyplot, no global backend state, works headless
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    figure = Figure(figsize=figsize, dpi=120)
    FigureCanvasAgg(figure)
    return figure


def plot_trajectory_xy(
    path: str | Path, estimated: PoseSeries, ground_truth: PoseSeries | None = None, title: str = ""
) -> Path:
    """One trajectory against ground truth (`draw_trajectory_xy`), written atomically to path (a .png)."""
    figure = _figure((6, 6))
    draw_trajectory_xy(figure.add_subplot(), estimated, ground_truth, title)
    return save_png(figure, path)


def plot_trajectory_panels(
    path: str | Path, rows: list[list[tuple[str, PoseSeries, PoseSeries | None]]], title: str = ""
) -> Path:
    """A grid of top views, rows[i][j] = (title, estimate, ground truth), e.g. one row per
    terrain: its longest bag and its worst; written atomically to path (a .png)."""
    n_cols = max(len(r) for r in rows)
    figure = _figure((5.0 * n_cols, 5.0 * len(rows)))
    for i, row in enumerate(rows):
        for j, (panel_title, estimated, ground_truth) in enumerate(row):
            draw_trajectory_xy(
                figure.add_subplot(len(rows), n_cols, i * n_cols + j + 1), estimated, ground_truth, panel_title
            )
    if title:
        figure.suptitle(title)
    figure.tight_layout()
    return save_png(figure, path)
