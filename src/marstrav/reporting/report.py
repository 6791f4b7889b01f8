"""`make report`: the ablation table, findings and figures from stored metrics alone."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

from omegaconf import DictConfig

from marstrav.config_types import to_typed
from marstrav.errors import InputError
from marstrav.io.files import atomic_path, write_json
from marstrav.reporting.findings import FindingsConfig
from marstrav.reporting.tables import ROW_LABELS, AblationResults, write_ablation_report


def _figure():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def save_error_vs_speed(evaluate_metrics: dict, path: Path) -> Path:
    """Test MAE per driving speed, one line per row."""
    plt = _figure()
    fig, ax = plt.subplots(figsize=(7, 4.5), constrained_layout=True)
    for row, groups in evaluate_metrics["groups"].items():
        speeds = sorted(groups["per_speed"], key=float)
        ax.plot([float(s) for s in speeds], [groups["per_speed"][s]["mae"] for s in speeds], "o-",
                label=ROW_LABELS.get(row, row))
    ax.set_xlabel("driving speed [m/s]")
    ax.set_ylabel("MAE on [0, 1] TC")
    ax.set_title("test error vs speed")
    ax.legend(fontsize=7)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110, format="png", metadata={"Software": None})
    plt.close(fig)
    return path


def save_training_curves(models_dir: Path, path: Path, variants=("full", "no_color", "no_image_encoder")) -> Path:
    """Train loss and validation MAE per validation check (each variant's curves.json, one row
    per check), against the optimiser step, one colour each."""
    plt = _figure()
    fig, (ax_loss, ax_mae) = plt.subplots(1, 2, figsize=(11, 4.2), constrained_layout=True)
    for variant in variants:
        source = models_dir / variant / "curves.json"
        if not source.is_file():
            continue
        curves = json.loads(source.read_text())
        steps = [c["step"] for c in curves]
        ax_loss.plot(steps, [c.get("train_loss") for c in curves], "o-", label=variant)
        ax_mae.plot(steps, [c.get("val_mae") for c in curves], "o-", label=variant)
    ax_loss.set(xlabel="optimiser step", ylabel="train loss (Huber + smoothness), mean since last check",
                title="training")
    ax_mae.set(xlabel="optimiser step", ylabel="validation MAE", title="validation")
    ax_loss.legend()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110, format="png", metadata={"Software": None})
    plt.close(fig)
    return path


def headline_metrics(results: AblationResults) -> dict:
    """The table in a few numbers, for `dvc metrics show` and `dvc exp show`: each row's MAE, its paired Delta MAE to the full model (row minus full) with the interval's
    ends, and the full model's MAE over the constant's. ablation.json keeps the rest."""
    rows = results.rows
    out: dict = {"mae": {k: round(r.mae, 6) for k, r in rows.items()}}
    others = {k: r for k, r in rows.items() if k != "full"}
    out["delta_mae"] = {k: round(r.delta_mae, 6) for k, r in others.items()}
    out["delta_mae_lo"] = {k: round(r.delta_mae_ci[0], 6) for k, r in others.items()}
    out["delta_mae_hi"] = {k: round(r.delta_mae_ci[1], 6) for k, r in others.items()}
    if "full" in rows and "constant" in rows and rows["constant"].mae > 0:
        out["full_to_constant_mae"] = round(rows["full"].mae / rows["constant"].mae, 4)
    return out


# Per-stage metric files (reports/metrics/<name>.json) that the run summary gathers.
SUMMARY_SOURCES = ("terrain_*", "simulate_*", "odometry", "labels", "dataset", "label_quality", "train_*")


def run_summary(metrics_dir: Path, results: AblationResults) -> dict:
    """reports/summary.json: the run on one line of `dvc metrics show` / `dvc exp
    show`: every stage's own metrics file under its name, and the table's headline
    (`headline_metrics`) under `table`. One file, not one per stage: DVC's table has a
    row per file and a column per key of any file, so fifteen files made 2 MB of dashes."""
    summary: dict = {}
    for pattern in SUMMARY_SOURCES:
        for path in sorted(metrics_dir.glob(f"{pattern}.json")):
            summary[path.stem] = json.loads(path.read_text())
    summary["table"] = headline_metrics(results)
    return summary


def write_report(cfg: DictConfig) -> None:
    reports = Path(cfg.paths.reports)
    source = reports / "metrics" / "ablation.json"
    if not source.is_file():
        raise InputError(source, "missing: run the evaluate stage first (dvc repro)")
    results = AblationResults.from_json(source)
    evaluate = reports / "metrics" / "evaluate.json"
    evaluate_metrics = json.loads(evaluate.read_text()) if evaluate.is_file() else {}
    if isinstance(evaluate_metrics.get("duration_s"), (int, float)):
        # ablation.json is written inside evaluate, before its duration is known
        durations = {**results.stage_durations_s, "evaluate": float(evaluate_metrics["duration_s"])}
        results = dataclasses.replace(results, stage_durations_s=durations)
    write_ablation_report(results, reports / "ablation.md", reports / "ablation.csv",
                          to_typed(cfg.eval.findings, FindingsConfig, "eval.findings"))
    write_json(reports / "summary.json", run_summary(reports / "metrics", results))
    if evaluate_metrics:
        save_error_vs_speed(evaluate_metrics, Path(cfg.paths.figures) / "error_vs_speed.png")
    save_training_curves(Path(cfg.train.models_dir), Path(cfg.paths.figures) / "training_curves.png")
