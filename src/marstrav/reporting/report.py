"""`make report`: the ablation table, findings and figures from stored metrics alone."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

from omegaconf import DictConfig

from marstrav.config_types import to_typed
from marstrav.configs.evaluation import FindingsConfig
from marstrav.errors import InputError
from marstrav.evaluation.results import ROW_LABELS, AblationResults
from marstrav.figures import pyplot, save_png
from marstrav.io.files import atomic_path, write_json
from marstrav.layout import Layout
from marstrav.models.variants import variant_names
from marstrav.reporting.findings import findings_paragraph
from marstrav.reporting.tables import csv_table, markdown_table, report_notes
from marstrav.training.run_state import read_run_state


def markdown_report(results: AblationResults, findings_config: FindingsConfig) -> str:
    """reports/ablation.md: the table, the findings it supports, how to read it."""
    paragraph = findings_paragraph(results, findings_config)
    notes = "\n".join(f"- {note}" for note in report_notes(results))
    return (
        f"# Ablation results\n\nOur reproduction of the paper's Table \"Ablation results\", with the paper's "
        f"numbers beside ours.\n\n{markdown_table(results)}\n\n## Findings\n\n{paragraph}\n\n"
        f"## Notes\n\n{notes}\n"
    )


def write_ablation_report(
    results: AblationResults, markdown_path: str | Path, csv_path: str | Path, findings_config: FindingsConfig
) -> tuple[Path, Path]:
    """reports/ablation.md and reports/ablation.csv, each written atomically."""
    for path, text in ((markdown_path, markdown_report(results, findings_config)), (csv_path, csv_table(results))):
        with atomic_path(path) as tmp:
            tmp.write_text(text)
    return Path(markdown_path), Path(csv_path)


def save_error_vs_speed(evaluate_metrics: dict, path: Path) -> Path:
    """Test MAE per driving speed, one line per row."""
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(7, 4.5), constrained_layout=True)
    for row, groups in evaluate_metrics["groups"].items():
        speeds = sorted(groups["per_speed"], key=float)
        ax.plot(
            [float(s) for s in speeds],
            [groups["per_speed"][s]["mae"] for s in speeds],
            "o-",
            label=ROW_LABELS.get(row, row),
        )
    ax.set_xlabel("driving speed [m/s]")
    ax.set_ylabel("MAE on [0, 1] TC")
    ax.set_title("test error vs speed")
    ax.legend(fontsize=7)
    return save_png(fig, path, dpi=110)


def save_training_curves(layout: Layout, path: Path, variants) -> Path:
    """Train loss and validation MAE per validation check (each variant's curves.json, one row
    per check), against the optimiser step, one colour each."""
    plt = pyplot()
    fig, (ax_loss, ax_mae) = plt.subplots(1, 2, figsize=(11, 4.2), constrained_layout=True)
    for variant in variants:
        source = layout.curves(variant)
        if not source.is_file():
            continue
        curves = json.loads(source.read_text())
        steps = [c["step"] for c in curves]
        ax_loss.plot(steps, [c.get("train_loss") for c in curves], "o-", label=variant)
        ax_mae.plot(steps, [c.get("val_mae") for c in curves], "o-", label=variant)
    ax_loss.set(
        xlabel="optimiser step", ylabel="train loss (Huber + smoothness), mean since last check", title="training"
    )
    ax_mae.set(xlabel="optimiser step", ylabel="validation MAE", title="validation")
    ax_loss.legend()
    return save_png(fig, path, dpi=110)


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


def stage_durations(layout: Layout, variants) -> dict[str, float]:
    """Every stage's duration (s), by name, from the report stage's declared inputs: the
    `duration_s` of each stage's reports/metrics/<name>.json and, for training, of each
    variant's checkpoints/run.json (`train_<variant>`), where the train stage keeps its
    run-specific facts so that its metrics file repeats exactly."""
    durations = {}
    for path in sorted(layout.metrics_dir.glob("*.json")):
        metrics = json.loads(path.read_text())
        value = metrics.get("duration_s") if isinstance(metrics, dict) else None
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            durations[path.stem] = float(value)
    for variant in variants:
        value = read_run_state(layout.run_state(variant)).get("duration_s")
        if value is not None:
            durations[f"train_{variant}"] = float(value)
    return dict(sorted(durations.items()))


def write_report(cfg: DictConfig) -> None:
    layout = Layout.from_paths(cfg.paths)
    source = layout.metrics("ablation")
    if not source.is_file():
        raise InputError(source, "missing: run the evaluate stage first (dvc repro)")
    variants = variant_names(cfg)
    results = dataclasses.replace(
        AblationResults.from_json(source), stage_durations_s=stage_durations(layout, variants)
    )
    evaluate = layout.metrics("evaluate")
    evaluate_metrics = json.loads(evaluate.read_text()) if evaluate.is_file() else {}
    write_ablation_report(
        results,
        layout.ablation_table("md"),
        layout.ablation_table("csv"),
        to_typed(cfg.eval.findings, FindingsConfig, "eval.findings"),
    )
    write_json(layout.report("summary"), run_summary(layout.metrics_dir, results))
    if evaluate_metrics:
        save_error_vs_speed(evaluate_metrics, layout.figure("error_vs_speed"))
    save_training_curves(layout, layout.figure("training_curves"), variants)
