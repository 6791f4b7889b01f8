"""The navigation report: means, paired differences and findings on drives worked out by hand."""

import csv
import io

import numpy as np
import pytest

from marstrav.configs.evaluation import BootstrapConfig
from marstrav.evaluation.metrics import resample_counts
from marstrav.navigate.report import (
    CSV_COLUMNS,
    csv_table,
    drive_table,
    findings,
    mean_interval,
    ordered_sources,
    paired_delta,
    reason_class,
    summarise_sources,
    write_navigation_report,
)
from marstrav.navigate.results import DriveRecord

BOOT = BootstrapConfig(n_boot=400, alpha=0.05, seed=7, resample_by="pair")


def drive(pair, source, tc, length_m=10.0, success=True, reason=None, terrain="plains"):
    return DriveRecord(
        terrain=terrain,
        pair_id=pair,
        source=source,
        success=success,
        status="ok" if success else "failed",
        reason=reason,
        realised_tc=tc,
        n_tc_cells=0 if tc is None else 50,
        path_length_m=length_m,
        time_s=60.0,
        straight_line_m=9.0,
        final_goal_error_m=0.2 if success else 4.0,
        n_replans=3,
        start_xy_m=(0.0, 0.0),
        goal_xy_m=(9.0, 0.0),
        path_xy_m=[(0.0, 0.0), (9.0, 0.0)],
        bag=f"{pair}/{source}",
    )


def source_drives(source, tcs, lengths=(10.0, 10.0, 10.0), successes=(True, True, True)):
    return [drive(f"p{i}", source, tc, length, ok) for i, (tc, length, ok) in enumerate(zip(tcs, lengths, successes))]


# Pairs p0..p2. constant: TC 0.3, 0.4, 0.5 (mean 0.4), lengths 10, 12, 14 (mean 12), success 1, 1, 0.
# oracle: TC 0.1, 0.25, 0.35 (mean 0.2333), lengths 11, 13, 17 (mean 13.667), all succeed.
# Per pair oracle - constant: TC -0.2, -0.15, -0.15 (mean -0.1667), length +1, +1, +3 (mean 1.6667).
CONSTANT = source_drives("constant", (0.3, 0.4, 0.5), (10.0, 12.0, 14.0), (True, True, False))
ORACLE = source_drives("oracle", (0.1, 0.25, 0.35), (11.0, 13.0, 17.0))


def by_source(summaries):
    return {s.source: s for s in summaries}


def test_means_and_paired_differences_are_the_hand_values():
    s = by_source(summarise_sources(CONSTANT + ORACLE, BOOT))
    assert s["constant"].mean_tc.value == pytest.approx(0.4)
    assert s["oracle"].mean_tc.value == pytest.approx(0.7 / 3)
    assert s["constant"].mean_length_m.value == pytest.approx(12.0)
    assert s["oracle"].mean_length_m.value == pytest.approx(41.0 / 3)
    assert s["constant"].success_rate.value == pytest.approx(2 / 3)
    assert s["oracle"].success_rate.value == pytest.approx(1.0)
    assert s["oracle"].delta_tc.value == pytest.approx(-0.5 / 3)
    assert s["oracle"].delta_length_m.value == pytest.approx(5.0 / 3)
    assert s["oracle"].delta_success_rate.value == pytest.approx(1 / 3)
    assert s["constant"].delta_tc is None and s["constant"].delta_success_rate is None


def test_a_clear_effect_has_an_interval_that_excludes_zero():
    # every per-pair ΔTC lies in [-0.2, -0.15], so every resampled mean does too
    delta = by_source(summarise_sources(CONSTANT + ORACLE, BOOT))["oracle"].delta_tc
    assert -0.2 - 1e-12 <= delta.low <= delta.high <= -0.15 + 1e-12
    assert delta.high < 0


def test_identical_sources_have_the_paired_interval_exactly_zero():
    geometric = [drive(d.pair_id, "geometric", d.realised_tc, d.path_length_m, d.success) for d in CONSTANT]
    s = by_source(summarise_sources(CONSTANT + geometric, BOOT))["geometric"]
    for e in (s.delta_tc, s.delta_length_m, s.delta_success_rate):
        assert (e.value, e.low, e.high) == (0.0, 0.0, 0.0)


def test_with_one_resample_the_interval_is_that_resample_s_mean():
    config = BootstrapConfig(n_boot=1, alpha=0.05, seed=3, resample_by="pair")
    counts = resample_counts(3, 1, 3)[0]
    values = np.array([1.0, 2.0, 6.0])
    e = mean_interval(values, config)
    expected = float(counts @ values) / 3  # e.g. counts (2, 0, 1): (2 + 6) / 3
    assert e.value == pytest.approx(3.0)
    assert e.low == pytest.approx(expected) and e.high == pytest.approx(expected)


def test_a_drive_without_realised_tc_is_left_out_of_tc_means_and_pairs():
    constant = source_drives("constant", (0.3, None, 0.5))
    s = by_source(summarise_sources(constant + ORACLE, BOOT))
    assert s["constant"].mean_tc.value == pytest.approx(0.4)  # (0.3 + 0.5) / 2
    assert s["constant"].n_tc_drives == 2
    assert s["oracle"].n_tc_pairs == 2
    assert s["oracle"].delta_tc.value == pytest.approx(-0.175)  # (-0.2 - 0.15) / 2, pairs p0 and p2
    assert paired_delta(np.array([np.nan]), np.array([0.1]), BOOT) is None


def test_failed_drives_count_in_tc_and_length_means():
    failed = source_drives("oracle", (0.1, 0.2, 0.9), (5.0, 5.0, 2.0), (True, True, False))
    s = by_source(summarise_sources(CONSTANT + failed, BOOT))["oracle"]
    assert s.mean_tc.value == pytest.approx(0.4)  # (0.1 + 0.2 + 0.9) / 3
    assert s.mean_length_m.value == pytest.approx(4.0)


def test_findings_name_the_oracle_when_it_gives_easier_drives():
    text = findings(summarise_sources(CONSTANT + ORACLE, BOOT), BOOT.alpha)
    assert text.startswith("Easiest drives: oracle (mean realised TC 0.2333")
    assert "Sanity check holds" in text


def test_findings_pick_the_lowest_mean_tc_among_the_easier_sources():
    # full: TC 0.05, 0.15, 0.3 (mean 0.1667), per pair -0.25, -0.25, -0.2
    full = source_drives("full", (0.05, 0.15, 0.3))
    text = findings(summarise_sources(CONSTANT + ORACLE + full, BOOT), BOOT.alpha)
    assert text.startswith("Easiest drives: full (mean realised TC 0.1667")
    assert "Also measurably easier than the constant: oracle." in text


def test_findings_say_nothing_wins_when_every_interval_reaches_zero():
    # oracle - constant per pair: +0.1, -0.1, 0.0: mean 0, the interval straddles 0
    oracle = source_drives("oracle", (0.4, 0.3, 0.5))
    text = findings(summarise_sources(CONSTANT + oracle, BOOT), BOOT.alpha)
    assert text.startswith("No source's drives were measurably easier than the shortest path")
    assert "Sanity check holds" in text  # ΔTC 0 is "at most"


def test_findings_flag_an_oracle_worse_than_the_constant():
    oracle = source_drives("oracle", (0.5, 0.6, 0.7))  # +0.2 on every pair
    text = findings(summarise_sources(CONSTANT + oracle, BOOT), BOOT.alpha)
    assert "Sanity check FAILS" in text and "+0.2000 over 3 pairs" in text
    geometric = source_drives("geometric", (0.3, 0.4, 0.5))
    assert "Sanity check not run" in findings(summarise_sources(CONSTANT + geometric, BOOT), BOOT.alpha)


def test_failures_are_counted_by_the_text_before_the_first_colon():
    assert reason_class("stuck: below 0.05 m/s for 10 s") == "stuck"
    assert reason_class("left the map: at (3.0, 4.0): edge") == "left the map"
    assert reason_class("timed out") == "timed out"
    assert reason_class(None) == "unspecified"
    oracle = [
        drive("p0", "oracle", 0.1, success=False, reason="stuck: slip"),
        drive("p1", "oracle", 0.2, success=False, reason="stuck: rock"),
        drive("p2", "oracle", 0.3, success=False, reason="flipped: roll 95 deg"),
    ]
    s = by_source(summarise_sources(CONSTANT + oracle, BOOT))
    assert s["oracle"].failures == {"flipped": 1, "stuck": 2}
    assert s["constant"].failures == {"unspecified": 1}


def test_sources_come_in_the_fixed_order_then_sorted():
    assert ordered_sources({"zeta", "full", "constant", "alpha", "oracle"}) == [
        "constant",
        "oracle",
        "full",
        "alpha",
        "zeta",
    ]


def test_inconsistent_drives_raise_one_line_errors():
    with pytest.raises(ValueError, match="no drive records"):
        drive_table([])
    with pytest.raises(ValueError, match=r"pair plains/p2 has no drive by source\(s\) \['oracle'\]"):
        drive_table(CONSTANT + ORACLE[:2])
    with pytest.raises(ValueError, match="no 'constant' source"):
        drive_table(ORACLE)
    with pytest.raises(ValueError, match="driven twice"):
        drive_table(CONSTANT + CONSTANT[:1])


def test_csv_has_one_row_per_source_with_interval_columns():
    rows = list(csv.DictReader(io.StringIO(csv_table(summarise_sources(CONSTANT + ORACLE, BOOT)))))
    assert [r["source"] for r in rows] == ["constant", "oracle"]
    assert tuple(rows[0]) == CSV_COLUMNS
    assert {"mean_tc_low", "mean_tc_high", "delta_tc_low", "delta_length_m_high"} <= set(CSV_COLUMNS)
    assert rows[0]["delta_tc"] == "" and rows[0]["failures"] == "unspecified:1"
    assert float(rows[1]["delta_tc"]) == pytest.approx(-0.5 / 3)
    assert float(rows[1]["mean_length_m"]) == pytest.approx(41.0 / 3)


def test_the_report_files_are_written(tmp_path):
    md, table = write_navigation_report(CONSTANT + ORACLE, tmp_path / "navigation.md", tmp_path / "n.csv", BOOT)
    text = md.read_text()
    assert "| constant | 3 | 0.67 [" in text and "| reference |" in text
    assert "| oracle | 3 | 1.00 [1.00, 1.00] | +0.33 [" in text
    assert "## Findings" in text and "Easiest drives: oracle" in text
    assert table.read_text().startswith("source,n_drives,")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["n.csv", "navigation.md"]  # no temporary left
