"""The ablation table: the paper's rows and numbers, our intervals, JSON and file output."""

import csv
import dataclasses
import io
import json

import numpy as np
import pytest

from marstrav.config import REPO_ROOT
from marstrav.evaluation.metrics import ErrorSums
from marstrav.evaluation.results import ROW_LABELS, AblationResults, RowResult
from marstrav.reporting.report import write_ablation_report
from marstrav.reporting.tables import PAPER_ABLATION, csv_table, image_encoder_note, markdown_table, paper_delta_mae
from marstrav.testing.config import typed_config

PAPER_LABELS = [
    "Full model (baseline)",
    "No-Color-PointCloud (train)",
    "No-Image-Encoder (train)",
    "Occlude Image (test)",
    "Sparse Point Cloud (test)",
    "Add Gaussian Noise (test)",
]


def route_sums(level, n_routes=8, seed=0):
    rng = np.random.default_rng(seed)
    n_cells = rng.integers(50, 150, n_routes)
    per_route = level + rng.normal(0.0, 0.01, n_routes)
    return ErrorSums(tuple(f"r{r}" for r in range(n_routes)), per_route * n_cells, per_route**2 * n_cells, n_cells)


def results(pretrained=True, levels=None, observed_offset=-0.02):
    """Observed-cell rows: every level shifted by `observed_offset`, on 8 fewer cells a route."""
    levels = levels or {
        "full": 0.06,
        "no_color": 0.061,
        "no_image_encoder": 0.06,
        "occluded_image": 0.06,
        "sparse_pointcloud": 0.08,
        "noisy_inputs": 0.07,
        "constant": 0.15,
        "geometric": 0.10,
    }
    config = typed_config("eval.bootstrap", n_boot=200)
    full = route_sums(levels["full"])
    rows = {k: RowResult.from_error_sums(route_sums(v), full, config) for k, v in levels.items()}
    full_observed = observed_sums(levels["full"] + observed_offset)
    observed = {
        k: RowResult.from_error_sums(observed_sums(v + observed_offset), full_observed, config)
        for k, v in levels.items()
    }
    return AblationResults(
        rows,
        pretrained,
        config,
        {"occlusion_fraction": 0.25},
        True,
        {"train": 100.0, "evaluate": 20.0},
        ("route-level accumulated TC: see metrics",),
        observed,
    )


def observed_sums(level):
    sums = route_sums(level)
    n_cells = sums.n_cells - 8
    return ErrorSums(sums.keys, sums.sum_abs / sums.n_cells * n_cells, sums.sum_sq / sums.n_cells * n_cells, n_cells)


def test_the_paper_constant_holds_the_table_of_the_paper():
    assert PAPER_ABLATION == {
        "full": (0.0775, 0.0118),
        "no_color": (0.0637, 0.0084),
        "no_image_encoder": (0.0769, 0.0115),
        "occluded_image": (0.0775, 0.0118),
        "sparse_pointcloud": (0.0915, 0.0159),
        "noisy_inputs": (0.0860, 0.0143),
    }
    assert paper_delta_mae("sparse_pointcloud") == pytest.approx(0.014)
    assert paper_delta_mae("constant") is None


def test_table_lists_the_six_paper_rows_then_the_baselines_with_the_paper_numbers():
    table = markdown_table(results())
    lines = table.splitlines()
    assert "95% CI" in lines[0] and "Paper MAE" in lines[0] and "Paper ΔMAE" in lines[0]
    labels = [line.split("|")[1].strip() for line in lines[2:]]
    assert labels == PAPER_LABELS + ["Constant predictor (ours)", "Geometric costmap (ours)"]
    for line, key in zip(lines[2:], ROW_LABELS):
        cells = [c.strip() for c in line.split("|")[1:-1]]
        if key in PAPER_ABLATION:
            assert cells[3:5] == [f"{PAPER_ABLATION[key][0]:.4f}", f"{PAPER_ABLATION[key][1]:.4f}"]
        else:
            assert cells[3:5] == ["—", "—"] and cells[6] == "—"
        assert cells[1].count("[") == 1 and cells[2].count("[") == 1  # our MAE and MSE carry intervals
    sparse = [c.strip() for c in lines[6].split("|")[1:-1]]
    assert sparse[6] == "+0.0140" and sparse[5].startswith("+0.02")  # paper and our ΔMAE


def test_a_row_not_run_says_so():
    partial = results()
    rows = {k: v for k, v in partial.rows.items() if k != "no_image_encoder"}
    table = markdown_table(AblationResults(rows, True, partial.bootstrap))
    assert "| No-Image-Encoder (train) | not run | not run | 0.0769 | 0.0115 | not run | -0.0006 |" in table


def test_row_result_of_the_full_model_has_a_zero_delta():
    full = route_sums(0.06)
    row = RowResult.from_error_sums(full, full, typed_config("eval.bootstrap", n_boot=100))
    assert (row.delta_mae, *row.delta_mae_ci) == (0.0, 0.0, 0.0)
    assert row.mae_ci[0] <= row.mae <= row.mae_ci[1]
    assert row.n_routes == 8 and row.n_cells == int(full.n_cells.sum())


def test_results_round_trip_through_json(tmp_path):
    original = results(pretrained=False)
    path = original.to_json(tmp_path / "ablation.json")
    # Durations are run-specific: not in ablation.json (the report stage adds them).
    assert "stage_durations_s" not in path.read_text() and "rows_observed_cells" in path.read_text()
    assert AblationResults.from_json(path) == dataclasses.replace(original, stage_durations_s={})
    back = AblationResults.from_json(path)
    assert back.observed_rows["sparse_pointcloud"].n_cells == back.rows["sparse_pointcloud"].n_cells - 8 * 8
    with pytest.raises(ValueError, match="format_version 1, expected 2"):
        AblationResults.from_dict({**original.to_dict(), "format_version": 1})
    with pytest.raises(ValueError, match="unknown rows"):
        AblationResults.from_dict({**original.to_dict(), "rows": {"bogus": original.rows["full"].to_dict()}})


def test_report_files_are_written_with_table_findings_and_notes(tmp_path):
    md, csv_path = write_ablation_report(
        results(), tmp_path / "ablation.md", tmp_path / "ablation.csv", typed_config("eval.findings")
    )
    text = md.read_text()
    assert "## Findings" in text and "Sparse points hurt most" in text
    assert "## Notes" in text and "total 120 s" in text and "route-level accumulated TC" in text
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ablation.csv", "ablation.md"]  # no temporaries left
    table = list(csv.DictReader(io.StringIO(csv_path.read_text())))
    assert [r["row"] for r in table] == list(ROW_LABELS)
    assert float(table[0]["paper_mae"]) == 0.0775 and table[6]["paper_mae"] == ""
    assert float(table[4]["delta_mae_low"]) <= float(table[4]["delta_mae"]) <= float(table[4]["delta_mae_high"])
    assert csv_table(results()) == csv_path.read_text()


def test_write_report_sums_every_stage_duration_from_its_inputs(tmp_path):
    from omegaconf import OmegaConf

    from marstrav.reporting.report import write_report

    metrics = tmp_path / "reports" / "metrics"
    metrics.mkdir(parents=True)
    results().to_json(metrics / "ablation.json")
    # Each stage's metrics file holds its own duration; training's is in its run.json.
    (metrics / "evaluate.json").write_text(json.dumps({"duration_s": 45.0, "groups": {}}))
    (metrics / "simulate_rocky.json").write_text(json.dumps({"duration_s": 300.0}))
    run_json = tmp_path / "data" / "models" / "full" / "checkpoints" / "run.json"
    run_json.parent.mkdir(parents=True)
    run_json.write_text(json.dumps({"fingerprint": "f", "duration_s": 100.0}))
    cfg = OmegaConf.create(
        {
            "paths": {
                k: str(tmp_path / v) for k, v in OmegaConf.load(REPO_ROOT / "conf" / "paths" / "default.yaml").items()
            },
            "variants": {"full": {}, "no_color": {}},
            "eval": {"findings": dataclasses.asdict(typed_config("eval.findings"))},
        }
    )
    write_report(cfg)
    text = (tmp_path / "reports" / "ablation.md").read_text()
    assert "evaluate 45 s, simulate_rocky 300 s, train_full 100 s; total 445 s." in text


def test_observed_cell_columns_in_the_table_and_the_csv():
    res = results()
    lines = markdown_table(res).splitlines()
    header = [c.strip() for c in lines[0].split("|")[1:-1]]
    assert header[7:] == ["MAE (observed) [95% CI]", "ΔMAE (observed) [paired 95% CI]"]
    for line, key in zip(lines[2:], ROW_LABELS):
        cells = [c.strip() for c in line.split("|")[1:-1]]
        observed = res.observed_rows[key]
        assert cells[7] == f"{observed.mae:.4f} [{observed.mae_ci[0]:.4f}, {observed.mae_ci[1]:.4f}]"
        assert cells[8] == (
            "reference"
            if key == "full"
            else f"{observed.delta_mae:+.4f} [{observed.delta_mae_ci[0]:+.4f}, {observed.delta_mae_ci[1]:+.4f}]"
        )
    # Observed levels are the all-cell levels - 0.02: sparse 0.06 on observed cells, ΔMAE about +0.02 both ways.
    sparse = [c.strip() for c in lines[6].split("|")[1:-1]]
    assert sparse[7].startswith("0.06") and sparse[8].startswith("+0.02")
    without = markdown_table(dataclasses.replace(res, observed_rows={})).splitlines()
    assert without[2].endswith("| — | — |")
    table = list(csv.DictReader(io.StringIO(csv_table(res))))
    assert list(table[0])[:19] == [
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
    ]  # the paper's columns keep their place
    sparse_csv = table[4]
    assert float(sparse_csv["mae_observed"]) == res.observed_rows["sparse_pointcloud"].mae
    assert float(sparse_csv["delta_mae_observed_low"]) == res.observed_rows["sparse_pointcloud"].delta_mae_ci[0]
    assert int(sparse_csv["n_cells_observed"]) == int(sparse_csv["n_cells"]) - 64
    assert table[6]["paper_mae"] == "" and float(table[6]["mae_observed"]) == pytest.approx(0.13, abs=0.01)


def test_notes_give_the_share_of_observed_cells():
    from marstrav.reporting.tables import report_notes

    res = results()
    n_all, n_observed = res.rows["full"].n_cells, res.observed_rows["full"].n_cells
    note = next(n for n in report_notes(res) if n.startswith("MAE (observed)"))
    assert f"{n_observed} of {n_all} labelled cells ({100 * n_observed / n_all:.1f} %)" in note
    assert not any(n.startswith("MAE (observed)") for n in report_notes(dataclasses.replace(res, observed_rows={})))


def test_the_notes_name_the_encoder_its_weights_and_its_caveat():
    encoder = {
        "name": "dinov2_s14_pkg",
        "pretrained": True,
        "weights_sha256": "198644e37de36674" + "0" * 48,
        "image_size_px": 112,
        "caveat": "may be fine-tuned for saliency",
    }
    assert image_encoder_note(dataclasses.replace(results(), image_encoder=encoder)) == (
        "Image encoder: pretrained dinov2_s14_pkg, frozen, 112 px input (weights sha256 198644e37de36674...). "
        "Caveat: may be fine-tuned for saliency."
    )
    assert image_encoder_note(results(pretrained=False)).startswith("Image encoder: random initialisation")
    # and it survives ablation.json
    with_encoder = dataclasses.replace(results(), image_encoder=encoder)
    assert AblationResults.from_dict(with_encoder.to_dict()).image_encoder == encoder


def test_run_summary_gathers_stage_metrics_and_the_table_headline(tmp_path):
    """One file for `dvc metrics show`: each stage's metrics under its file's name (only the
    per-stage summaries, not ablation.json or evaluate.json), and the headline of the
    table: MAE per row, row minus full with its paired interval, full over constant."""
    from marstrav.reporting.report import run_summary

    metrics = tmp_path / "metrics"
    metrics.mkdir()
    (metrics / "odometry.json").write_text(json.dumps({"plains": {"ate_rmse_m_mean": 0.07}}))
    (metrics / "train_full.json").write_text(json.dumps({"global_step": 600}))
    (metrics / "evaluate.json").write_text(json.dumps({"groups": {"wide": 1}}))
    r = results(levels={"full": 0.06, "constant": 0.15})
    summary = run_summary(metrics, r)
    assert sorted(summary) == ["odometry", "table", "train_full"]
    assert summary["odometry"] == {"plains": {"ate_rmse_m_mean": 0.07}}
    table = summary["table"]
    assert table["mae"] == {"full": round(r.rows["full"].mae, 6), "constant": round(r.rows["constant"].mae, 6)}
    assert table["delta_mae"] == {"constant": round(r.rows["constant"].mae - r.rows["full"].mae, 6)}
    lo, hi = r.rows["constant"].delta_mae_ci
    assert (table["delta_mae_lo"]["constant"], table["delta_mae_hi"]["constant"]) == (round(lo, 6), round(hi, 6))
    assert lo < 0.09 < hi  # the levels differ by 0.09
    # 0.06 / 0.15 up to the routes' noise (sd 0.01 per route, 8 routes)
    assert table["full_to_constant_mae"] == pytest.approx(0.4, abs=0.05)
