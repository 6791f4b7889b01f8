"""The ablation table (paper, Table "Ablation results"): ours beside the paper's numbers.

`markdown_table` and `csv_table` render the evaluate stage's `AblationResults`
(`marstrav.evaluation.results`) beside the paper's numbers; `report_notes` says how to
read them. Deltas are row minus our full model: positive means the row's error is larger.
"""

from __future__ import annotations

import csv
import io

from marstrav.evaluation.results import REFERENCE_ROW, ROW_LABELS, AblationResults, RowResult

# (MAE, MSE) of paper.tex, Table "Ablation results" (\label{tab:ablation_res}).
PAPER_ABLATION = {
    "full": (0.0775, 0.0118),
    "no_color": (0.0637, 0.0084),
    "no_image_encoder": (0.0769, 0.0115),
    "occluded_image": (0.0775, 0.0118),
    "sparse_pointcloud": (0.0915, 0.0159),
    "noisy_inputs": (0.0860, 0.0143),
}


def paper_delta_mae(row: str) -> float | None:
    """The paper's MAE of `row` minus its full model's, None for rows it lacks."""
    if row not in PAPER_ABLATION:
        return None
    return PAPER_ABLATION[row][0] - PAPER_ABLATION[REFERENCE_ROW][0]


def ci_label(alpha: float) -> str:
    return f"{100 * (1 - alpha):g}% CI"


def _number(x: float) -> str:
    return f"{x:.4f}"


def _signed(x: float) -> str:
    return f"{x:+.4f}"


def _with_interval(value: float, interval: tuple[float, float], fmt=_number) -> str:
    return f"{fmt(value)} [{fmt(interval[0])}, {fmt(interval[1])}]"


def _delta_cell(key: str, row: RowResult) -> str:
    return "reference" if key == REFERENCE_ROW else _with_interval(row.delta_mae, row.delta_mae_ci, _signed)


def markdown_table(results: AblationResults) -> str:
    """The paper's columns, then MAE and ΔMAE on observed cells (labelled cells holding a point)."""
    ci = ci_label(results.bootstrap.alpha)
    header = [
        "Experiment",
        f"MAE [{ci}]",
        f"MSE [{ci}]",
        "Paper MAE",
        "Paper MSE",
        f"ΔMAE to our baseline [paired {ci}]",
        "Paper ΔMAE",
        f"MAE (observed) [{ci}]",
        f"ΔMAE (observed) [paired {ci}]",
    ]
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for key, label in ROW_LABELS.items():
        row, observed = results.rows.get(key), results.observed_rows.get(key)
        paper = PAPER_ABLATION.get(key)
        paper_delta = paper_delta_mae(key)
        ours = (
            ["not run"] * 3
            if row is None
            else [_with_interval(row.mae, row.mae_ci), _with_interval(row.mse, row.mse_ci), _delta_cell(key, row)]
        )
        on_observed = (
            ["not run"] * 2
            if row is None
            else ["—"] * 2
            if observed is None
            else [_with_interval(observed.mae, observed.mae_ci), _delta_cell(key, observed)]
        )
        cells = [
            label,
            ours[0],
            ours[1],
            *(("—", "—") if paper is None else map(_number, paper)),
            ours[2],
            "—" if paper_delta is None else ("reference" if key == REFERENCE_ROW else _signed(paper_delta)),
            *on_observed,
        ]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


_METRICS = ("mae", "mse", "delta_mae", "delta_mse")
CSV_COLUMNS = (
    "row",
    "experiment",
    "mae",
    "mae_low",
    "mae_high",
    "mse",
    "mse_low",
    "mse_high",
    "paper_mae",
    "paper_mse",
    "delta_mae",
    "delta_mae_low",
    "delta_mae_high",
    "paper_delta_mae",
    "delta_mse",
    "delta_mse_low",
    "delta_mse_high",
    "n_cells",
    "n_routes",
    *(f"{name}_observed{end}" for name in _METRICS for end in ("", "_low", "_high")),
    "n_cells_observed",
    "n_routes_observed",
)


def _csv_fields(row: RowResult, suffix: str = "") -> dict:
    line = {}
    for name in _METRICS:
        line[f"{name}{suffix}"] = getattr(row, name)
        line[f"{name}{suffix}_low"], line[f"{name}{suffix}_high"] = getattr(row, f"{name}_ci")
    line[f"n_cells{suffix}"], line[f"n_routes{suffix}"] = row.n_cells, row.n_routes
    return line


def csv_table(results: AblationResults) -> str:
    """One line per row of ROW_LABELS; empty fields where a row was not run or the paper lacks it."""
    out = io.StringIO()
    writer = csv.DictWriter(out, fieldnames=CSV_COLUMNS, lineterminator="\n")
    writer.writeheader()
    for key, label in ROW_LABELS.items():
        line = {"row": key, "experiment": label, "paper_delta_mae": paper_delta_mae(key)}
        if key in PAPER_ABLATION:
            line["paper_mae"], line["paper_mse"] = PAPER_ABLATION[key]
        if key in results.rows:
            line.update(_csv_fields(results.rows[key]))
        if key in results.observed_rows:
            line.update(_csv_fields(results.observed_rows[key], "_observed"))
        writer.writerow({k: "" if v is None else v for k, v in line.items()})
    return out.getvalue()


def report_notes(results: AblationResults) -> list[str]:
    """How to read the table: metric, intervals, corruptions, baselines, run facts."""
    boot = results.bootstrap
    n_routes = max((r.n_routes for r in results.rows.values()), default=0)
    notes = [
        "MAE and MSE are on the [0, 1] TC scale, pooled over the labelled BEV cells of all test frames "
        "(sum of |error| over labelled cells / number of labelled cells).",
        f"Intervals: {ci_label(boot.alpha)} percentile bootstrap over {n_routes} test routes (resampling unit "
        f"`{boot.resample_by}`, {boot.n_boot} resamples, seed {boot.seed}). ΔMAE is the row minus our full model, "
        "with a paired bootstrap (the same route resamples for both rows); an interval that excludes 0 is a "
        "difference the test routes support.",
        "Test-time rows run the full model's weights, as in the paper. Corruption settings: "
        + (", ".join(f"{k} = {v}" for k, v in sorted(results.corruption.items())) or "not recorded")
        + ".",
        "Baselines (not in the paper): the constant predictor is the training split's mean label; the geometric "
        "costmap combines slope, step height and roughness per cell from the LiDAR points alone, linearly, with "
        "weights fitted by least squares on the training split (clipped to [0, 1]).",
        image_encoder_note(results),
    ]
    observed, every = results.observed_rows.get(REFERENCE_ROW), results.rows.get(REFERENCE_ROW)
    if observed is not None and every is not None and every.n_cells:
        notes.insert(
            2,
            f"MAE (observed) and ΔMAE (observed): the same metric and intervals over the observed "
            f"cells only, the labelled cells that hold at least one LiDAR point of the clean frame "
            f"(binned as the network's pillars): {observed.n_cells} of {every.n_cells} labelled cells "
            f"({100 * observed.n_cells / every.n_cells:.1f} %). Every row, the corrupted ones too, is "
            f"scored on these same cells, so the paired ΔMAE still compares like with like.",
        )
    if results.stage_durations_s:
        parts = ", ".join(f"{k} {v:.0f} s" for k, v in results.stage_durations_s.items())
        notes.append(f"Stage durations: {parts}; total {sum(results.stage_durations_s.values()):.0f} s.")
    return notes + list(results.notes)


def image_encoder_note(results: AblationResults) -> str:
    """Which frozen image encoder the full model ran, and the caveat its weights carry."""
    encoder = results.image_encoder
    if not results.image_encoder_pretrained:
        return (
            "Image encoder: random initialisation (image_encoder=random, or no pretrained weights given); "
            "its embeddings carry no pretrained semantics."
        )
    name = encoder.get("name", "pretrained weights")
    size = f", {encoder['image_size_px']} px input" if encoder.get("image_size_px") else ""
    sha = f" (weights sha256 {encoder['weights_sha256'][:16]}...)" if encoder.get("weights_sha256") else ""
    caveat = f" Caveat: {encoder['caveat']}." if encoder.get("caveat") else ""
    return f"Image encoder: pretrained {name}, frozen{size}{sha}.{caveat}"
