"""Top view of an estimated trajectory against ground truth, as a PNG."""

from __future__ import annotations

from pathlib import Path

from marstrav.io.bags import PoseSeries
from marstrav.figures import save_png

from .metrics import anchored_to_first_pose


def plot_trajectory_xy(
    path: str | Path, estimated: PoseSeries, ground_truth: PoseSeries | None = None, title: str = ""
) -> Path:
    """x-y of both trajectories, written atomically to path (a .png).

    With ground truth, the estimate is drawn anchored at the first ground-truth pose
    (as the drift is measured), so the gap at the end is the accumulated drift.
    """
    # Figure + Agg canvas: no pyplot, no global backend state, works headless
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    figure = Figure(figsize=(6, 6), dpi=120)
    FigureCanvasAgg(figure)
    axes = figure.add_subplot()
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
    axes.legend(loc="best")
    axes.set_title(title or "trajectory, top view")
    return save_png(figure, path)
