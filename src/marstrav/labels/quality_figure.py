"""reports/figures/label_quality.png: do the labels repeat, and do they follow steering?"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from marstrav.figures import pyplot, save_png

_CURVATURE_BINS_PER_M = np.array([0.0, 0.02, 0.05, 0.1, 0.2, 0.3, 0.5, 1.0])


def save_label_quality_figure(report: dict, panels: dict, path: Path) -> Path:
    """Left: the two drives' labels on shared cells (default labels). Middle: mean TC
    per curvature bin, per variant. Right: each variant's errors against the constant."""
    plt = pyplot()

    fig, axes = plt.subplots(1, 3, figsize=(16, 4.8), constrained_layout=True)
    pairs = panels["default"]["pairs"]
    axes[0].hist2d(pairs.a, pairs.b, bins=40, range=[[0, 1], [0, 1]], cmap="magma", cmin=1)
    axes[0].plot([0, 1], [0, 1], "w--", lw=1)
    d = report["default"]
    axes[0].set_title(
        f"default: drive A vs drive B on {len(pairs)} shared cells\n"
        f"MAE {d['cross_drive_mae']:.3f} (constant {d['constant_mae']:.3f}), r {d['cross_drive_r']:.2f}"
        if len(pairs)
        else "default: no shared cells"
    )
    axes[0].set_xlabel("TC, slower drive")
    axes[0].set_ylabel("TC, faster drive")
    centres = 0.5 * (_CURVATURE_BINS_PER_M[1:] + _CURVATURE_BINS_PER_M[:-1])
    for name, panel in panels.items():
        which = np.digitize(panel["curvature"], _CURVATURE_BINS_PER_M) - 1
        means = [panel["tc"][which == k].mean() if np.any(which == k) else np.nan for k in range(len(centres))]
        axes[1].plot(centres, means, "o-", label=f"{name} (Spearman {report[name]['curvature_spearman']:.2f})")
    axes[1].set_xscale("symlog", linthresh=0.02)
    axes[1].set_xlabel("path curvature [1/m]")
    axes[1].set_ylabel("mean normalised TC")
    axes[1].set_title("TC against steering")
    axes[1].legend(fontsize=8)
    names = list(panels)
    x = np.arange(len(names))
    ratio = [_ratio(report[n]["cross_drive_mae"], report[n]["constant_mae"]) for n in names]
    oracle = [_ratio(report[n]["oracle_mae"], report[n]["oracle_constant_mae"]) for n in names]
    axes[2].bar(x - 0.2, ratio, 0.4, label="cross-drive MAE / constant MAE")
    axes[2].bar(x + 0.2, oracle, 0.4, label="DTM-oracle MAE / constant MAE")
    targets = report.get("targets", {})
    for key, style in (("cross_drive_to_constant_max", "C0--"), ("oracle_to_constant_max", "C1--")):
        if key in targets:
            axes[2].axhline(targets[key], color=style[:2], ls="--", lw=1)
    axes[2].set_xticks(x, names, rotation=15)
    axes[2].set_ylim(0, 1.3)
    axes[2].set_title("below 1: better than a constant (dashed: targets)")
    axes[2].legend(fontsize=8)
    return save_png(fig, path, dpi=100)


def _ratio(a, b) -> float:
    return float(a) / float(b) if a is not None and b else np.nan
