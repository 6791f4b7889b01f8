"""The navigation report (issue #15): how each costmap source's drives went, with intervals.

Reads the drive records (`marstrav.navigate.results`). The unit of every interval is the
pair (terrain, pair_id): each pair is driven once by every source, so a percentile
bootstrap over pairs (`resample_counts`) gives each source's interval, and the same
resample of pairs for two sources gives a paired interval of their difference.

- Success rate: over all pairs (every drive counts, 1 reached the goal, 0 not).
- Mean realised TC and mean path length: over every drive with a value, failed drives
  too (a failed drive's TC is still what the rover felt on the way). A drive with
  ``realised_tc`` None (no labelled cell) is left out of the TC means.
- Δ to the constant source (source minus constant): over the pairs where both drives
  have a value, each resample drawing the same pairs for both. The constant costmap
  plans the shortest path, so ΔTC < 0 is a drive the costmap made easier.
"""

from __future__ import annotations

import csv
import io
from collections import Counter
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from marstrav.configs.evaluation import BootstrapConfig
from marstrav.evaluation.metrics import Estimate, resample_counts
from marstrav.io.files import atomic_path

from .results import DriveRecord

REFERENCE_SOURCE = "constant"  # the shortest path: what every other source is compared with
SOURCE_ORDER = ("constant", "oracle", "geometric", "full", "no_color", "no_image_encoder")
NO_REASON = "unspecified"  # failure class of a failed drive without a reason


def ordered_sources(names) -> list[str]:
    """SOURCE_ORDER's names that are present, then any other in sorted order."""
    names = set(names)
    return [s for s in SOURCE_ORDER if s in names] + sorted(names - set(SOURCE_ORDER))


def reason_class(reason: str | None) -> str:
    """The text before the first ':' of a failure reason ("stuck: 12 s below 0.05 m/s" -> "stuck")."""
    head = (reason or "").split(":", 1)[0].strip()
    return head or NO_REASON


@dataclass(frozen=True)
class DriveTable:
    """The drives as a (pair, source) grid: `drives[source][i]` is pair `pairs[i]`'s drive."""

    pairs: tuple[tuple[str, str], ...]  # (terrain, pair_id), sorted
    drives: dict[str, tuple[DriveRecord, ...]]  # source -> one drive per pair

    def values(self, source: str, value: Callable[[DriveRecord], float | None]) -> np.ndarray:
        """(n_pairs,) float of `value` per drive, NaN where it gives None."""
        out = [value(d) for d in self.drives[source]]
        return np.array([np.nan if v is None else float(v) for v in out])


def drive_table(drives: Sequence[DriveRecord]) -> DriveTable:
    """Checks every pair is driven exactly once by every source and one source is the constant."""
    if not drives:
        raise ValueError("navigation report: no drive records")
    by_key: dict[tuple[str, str, str], DriveRecord] = {}
    for d in drives:
        key = (d.terrain, d.pair_id, d.source)
        if key in by_key:
            raise ValueError(f"navigation report: pair {d.terrain}/{d.pair_id} driven twice by source {d.source!r}")
        by_key[key] = d
    pairs = tuple(sorted({(d.terrain, d.pair_id) for d in drives}))
    sources = ordered_sources(d.source for d in drives)
    for terrain, pair_id in pairs:
        missing = [s for s in sources if (terrain, pair_id, s) not in by_key]
        if missing:
            raise ValueError(f"navigation report: pair {terrain}/{pair_id} has no drive by source(s) {missing}")
    if REFERENCE_SOURCE not in sources:
        raise ValueError(f"navigation report: no {REFERENCE_SOURCE!r} source to compare with (sources {sources})")
    return DriveTable(pairs, {s: tuple(by_key[(t, p, s)] for t, p in pairs) for s in sources})


def mean_interval(values: np.ndarray, config: BootstrapConfig) -> Estimate | None:
    """Mean of the finite values, percentile bootstrap over them (one unit each); None if none."""
    kept = values[np.isfinite(values)]
    if len(kept) == 0:
        return None
    counts = resample_counts(len(kept), config.n_boot, config.seed)
    resampled = counts @ kept / len(kept)  # each resample draws len(kept) units
    low, high = np.quantile(resampled, [config.alpha / 2, 1 - config.alpha / 2])
    return Estimate(float(kept.mean()), float(low), float(high))


def paired_delta(values: np.ndarray, reference: np.ndarray, config: BootstrapConfig) -> Estimate | None:
    """values - reference over the pairs where both are finite, the same pairs resampled for both.

    The difference of two means over the same resampled pairs is the mean of the
    per-pair differences, so identical inputs give exactly [0, 0].
    """
    return mean_interval(values - reference, config)  # NaN in either side drops the pair


@dataclass(frozen=True)
class SourceSummary:
    source: str
    n_drives: int
    n_tc_drives: int  # drives with a realised TC
    n_tc_pairs: int  # pairs where this source and the constant both have a realised TC
    success_rate: Estimate
    mean_tc: Estimate | None
    mean_length_m: Estimate
    delta_success_rate: Estimate | None  # None for the constant itself
    delta_tc: Estimate | None
    delta_length_m: Estimate | None
    failures: dict[str, int]  # reason class -> drives that did not reach the goal


def _tc(d: DriveRecord) -> float | None:
    return d.realised_tc


def _length_m(d: DriveRecord) -> float:
    return d.path_length_m


def _success(d: DriveRecord) -> float:
    return float(d.success)


def summarise_sources(drives: Sequence[DriveRecord], config: BootstrapConfig) -> list[SourceSummary]:
    """One summary per source, in `ordered_sources` order."""
    table = drive_table(drives)
    ref_success, ref_tc, ref_length = (table.values(REFERENCE_SOURCE, f) for f in (_success, _tc, _length_m))
    out = []
    for source, rows in table.drives.items():
        success, tc, length = (table.values(source, f) for f in (_success, _tc, _length_m))
        is_ref = source == REFERENCE_SOURCE
        out.append(
            SourceSummary(
                source=source,
                n_drives=len(rows),
                n_tc_drives=int(np.isfinite(tc).sum()),
                n_tc_pairs=int((np.isfinite(tc) & np.isfinite(ref_tc)).sum()),
                success_rate=mean_interval(success, config),
                mean_tc=mean_interval(tc, config),
                mean_length_m=mean_interval(length, config),
                delta_success_rate=None if is_ref else paired_delta(success, ref_success, config),
                delta_tc=None if is_ref else paired_delta(tc, ref_tc, config),
                delta_length_m=None if is_ref else paired_delta(length, ref_length, config),
                failures=dict(sorted(Counter(reason_class(d.reason) for d in rows if not d.success).items())),
            )
        )
    return out


def _fmt(x: float, digits: int, signed: bool = False) -> str:
    return f"{x:+.{digits}f}" if signed else f"{x:.{digits}f}"


def _with_interval(e: Estimate | None, digits: int, signed: bool = False) -> str:
    if e is None:
        return "—"
    return f"{_fmt(e.value, digits, signed)} [{_fmt(e.low, digits, signed)}, {_fmt(e.high, digits, signed)}]"


def failures_text(failures: dict[str, int]) -> str:
    return ", ".join(f"{reason} {n}" for reason, n in failures.items()) or "none"


def findings(summaries: Sequence[SourceSummary], alpha: float) -> str:
    """Which source gives the easiest drives, decided from the paired ΔTC intervals; the oracle check."""
    ci = f"paired {100 * (1 - alpha):g}% CI"
    by_source = {s.source: s for s in summaries}
    easier = [s for s in summaries if s.delta_tc is not None and s.delta_tc.high < 0]
    if easier:
        best = min(easier, key=lambda s: s.mean_tc.value)
        others = [s.source for s in easier if s is not best]
        text = (
            f"Easiest drives: {best.source} (mean realised TC {best.mean_tc.value:.4f}; "
            f"ΔTC to the constant {_with_interval(best.delta_tc, 4, True)} over {best.n_tc_pairs} pairs, "
            f"{ci} entirely below 0)."
        )
        if others:
            text += f" Also measurably easier than the constant: {', '.join(others)}."
    else:
        text = (
            "No source's drives were measurably easier than the shortest path (the constant costmap): "
            f"no ΔTC {ci} lies entirely below 0."
        )
    oracle = by_source.get("oracle")
    if oracle is None or oracle.delta_tc is None:
        text += " Sanity check not run: no oracle drives with a realised TC paired with the constant's."
    elif oracle.delta_tc.value <= 0:
        text += (
            f" Sanity check holds: the oracle's mean realised TC is at most the constant's "
            f"(ΔTC {oracle.delta_tc.value:+.4f} over {oracle.n_tc_pairs} pairs)."
        )
    else:
        text += (
            f" Sanity check FAILS: the oracle's mean realised TC is above the constant's "
            f"(ΔTC {oracle.delta_tc.value:+.4f} over {oracle.n_tc_pairs} pairs): "
            "the planner or its cost weighting is wrong."
        )
    return text


def _tc_cell(s: SourceSummary) -> str:
    cell = _with_interval(s.mean_tc, 4)
    return cell if s.n_tc_drives == s.n_drives else f"{cell} ({s.n_tc_drives} of {s.n_drives} drives)"


def _delta_cell(e: Estimate | None, s: SourceSummary, digits: int) -> str:
    return "reference" if s.source == REFERENCE_SOURCE else _with_interval(e, digits, signed=True)


def markdown_table(summaries: Sequence[SourceSummary], alpha: float) -> str:
    ci = f"{100 * (1 - alpha):g}% CI"
    header = [
        "Source",
        "Drives",
        f"Success rate [{ci}]",
        f"Δ success [paired {ci}]",
        f"Mean realised TC [{ci}]",
        f"ΔTC to constant [paired {ci}]",
        f"Path length m [{ci}]",
        f"Δ length m [paired {ci}]",
        "Failures",
    ]
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for s in summaries:
        cells = [
            s.source,
            str(s.n_drives),
            _with_interval(s.success_rate, 2),
            _delta_cell(s.delta_success_rate, s, 2),
            _tc_cell(s),
            _delta_cell(s.delta_tc, s, 4),
            _with_interval(s.mean_length_m, 2),
            _delta_cell(s.delta_length_m, s, 2),
            failures_text(s.failures),
        ]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


ESTIMATES = ("success_rate", "delta_success_rate", "mean_tc", "delta_tc", "mean_length_m", "delta_length_m")
CSV_COLUMNS = (
    ("source", "n_drives", "n_tc_drives", "n_tc_pairs")
    + tuple(f"{name}{part}" for name in ESTIMATES for part in ("", "_low", "_high"))
    + ("failures",)
)


def csv_table(summaries: Sequence[SourceSummary]) -> str:
    """One line per source; empty fields where an estimate does not exist (the constant's Δ, no TC)."""
    out = io.StringIO()
    writer = csv.DictWriter(out, fieldnames=CSV_COLUMNS, lineterminator="\n")
    writer.writeheader()
    for s in summaries:
        line = {"source": s.source, "n_drives": s.n_drives, "n_tc_drives": s.n_tc_drives, "n_tc_pairs": s.n_tc_pairs}
        for name in ESTIMATES:
            e = getattr(s, name)
            for part, field in (("", "value"), ("_low", "low"), ("_high", "high")):
                line[f"{name}{part}"] = "" if e is None else getattr(e, field)
        line["failures"] = ";".join(f"{reason}:{n}" for reason, n in s.failures.items())
        writer.writerow(line)
    return out.getvalue()


def report_notes(drives: Sequence[DriveRecord], config: BootstrapConfig) -> list[str]:
    n_pairs = len({(d.terrain, d.pair_id) for d in drives})
    terrains = sorted({d.terrain for d in drives})
    ci = f"{100 * (1 - config.alpha):g}%"
    return [
        f"{n_pairs} start-goal pairs on {len(terrains)} terrain(s) ({', '.join(terrains)}), each driven once per "
        "source, planning on that source's costmap; the constant costmap plans the shortest path.",
        f"Intervals: {ci} percentile bootstrap over pairs ({config.n_boot} resamples, seed {config.seed}). "
        "Δ columns are the source minus the constant over the pairs where both drives have a value, with the "
        "same pairs resampled for both (paired); an interval that excludes 0 is a difference the pairs support.",
        "Success rate is over all pairs. Mean realised TC (mean normalised TC over the cells the drive labels, "
        "[0, 1]) and path length (ground truth, m) are over every drive with a value, failed drives included; "
        "a drive that labelled no cell has no realised TC and is left out of the TC columns.",
        "Failures: drives that did not reach the goal, by the text of their reason before the first ':'.",
    ]


def render_markdown(summaries: Sequence[SourceSummary], drives: Sequence[DriveRecord], config: BootstrapConfig) -> str:
    parts = [
        "# Closed-loop navigation",
        "",
        "How the rover's drives went when planning on each costmap source (issue #15).",
        "",
        markdown_table(summaries, config.alpha),
        "",
        "## Findings",
        "",
        findings(summaries, config.alpha),
        "",
        "## Notes",
        "",
        *(f"- {note}" for note in report_notes(drives, config)),
    ]
    return "\n".join(parts) + "\n"


def write_navigation_report(
    drives: Sequence[DriveRecord], md_path: str | Path, csv_path: str | Path, bootstrap: BootstrapConfig
) -> tuple[Path, Path]:
    """Writes the markdown report and its CSV, each atomically; ValueError on inconsistent drives."""
    summaries = summarise_sources(drives, bootstrap)  # checks the drives before anything is written
    markdown, table = render_markdown(summaries, drives, bootstrap), csv_table(summaries)
    for path, text in ((md_path, markdown), (csv_path, table)):
        with atomic_path(path) as tmp:
            tmp.write_text(text)
    return Path(md_path), Path(csv_path)
