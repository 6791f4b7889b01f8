"""Which of the paper's findings ("Ablation Study", "Analysis") hold in this run.

Each finding is decided from our numbers, from the paired bootstrap interval of a row's
ΔMAE to the full model (row minus full; positive means the row is worse), never
assumed: holds, does not hold, or not testable (a row was not run, or the run cannot
test it). With a randomly initialised image encoder the image branch carries no learned
semantics, so "removing it changes little" would be true by construction: the findings
about the image branch are then not testable.

The verdicts come from all labelled cells (the paper's metric); where a verdict on the
observed cells alone (labelled cells holding a LiDAR point) differs, one sentence says so.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from enum import Enum

from marstrav.configs.evaluation import FindingsConfig  # noqa: F401 - eval.findings, re-exported
from marstrav.evaluation.results import REFERENCE_ROW, ROW_LABELS, AblationResults, RowResult
from marstrav.reporting.tables import ci_label, paper_delta_mae

ABLATION_ROWS = ("no_color", "no_image_encoder", "occluded_image", "sparse_pointcloud", "noisy_inputs")
TERRAIN_SENTENCE = (
    "In the default terrain the terrain units differ in appearance only: every unit has the same "
    "rigid contact with one friction coefficient, as in the paper's simulator, so colour and image "
    "features can help only where appearance coincides with geometry."
)
RANDOM_ENCODER_SENTENCE = (
    "The image encoder ran from a random initialisation (no pretrained weights), so "
    "the findings about the image branch (No-Image-Encoder, Occlude Image and the image part "
    "of Add Gaussian Noise) are not testable in this run: a random encoder makes them true "
    "by construction."
)


class Outcome(str, Enum):
    HOLDS = "holds"
    DOES_NOT_HOLD = "does not hold"
    NOT_TESTABLE = "not testable"


@dataclass(frozen=True)
class Finding:
    claim: str
    outcome: Outcome
    evidence: str

    def sentence(self) -> str:
        return f"{self.claim}: {self.outcome.value} ({self.evidence})."


def _delta(key: str, row: RowResult) -> str:
    low, high = row.delta_mae_ci
    paper = paper_delta_mae(key)
    paper_text = "" if paper is None else f", paper {paper:+.4f}"
    return f"ΔMAE {row.delta_mae:+.4f} [{low:+.4f}, {high:+.4f}]{paper_text}"


def _not_run(claim: str, *keys: str) -> Finding:
    return Finding(claim, Outcome.NOT_TESTABLE, "row not run: " + ", ".join(ROW_LABELS[k] for k in keys))


def _contains_zero(row: RowResult) -> bool:
    return row.delta_mae_ci[0] <= 0.0 <= row.delta_mae_ci[1]


def sparse_hurts_most(rows: Mapping[str, RowResult]) -> Finding:
    """Holds when sparse has the largest ΔMAE of the five ablations and its interval is above 0."""
    claim = "Sparse points hurt most"
    if "sparse_pointcloud" not in rows:
        return _not_run(claim, "sparse_pointcloud")
    sparse = rows["sparse_pointcloud"]
    others = {k: rows[k] for k in ABLATION_ROWS if k != "sparse_pointcloud" and k in rows}
    runner_up = max(others, key=lambda k: others[k].delta_mae, default=None)
    largest = runner_up is None or sparse.delta_mae > others[runner_up].delta_mae
    hurts = sparse.delta_mae_ci[0] > 0.0
    reasons = ([] if hurts else ["it does not hurt: interval not above 0"]) + (
        [] if largest else [f"{ROW_LABELS[runner_up]} has the larger ΔMAE"]
    )
    compared = (
        "" if runner_up is None else f"; next largest: {ROW_LABELS[runner_up]} {others[runner_up].delta_mae:+.4f}"
    )
    evidence = _delta("sparse_pointcloud", sparse) + compared + ("" if not reasons else "; " + ", ".join(reasons))
    return Finding(claim, Outcome.HOLDS if hurts and largest else Outcome.DOES_NOT_HOLD, evidence)


def occlusion_barely_matters(rows: Mapping[str, RowResult], config: FindingsConfig, pretrained: bool) -> Finding:
    """Holds when the interval includes 0 or |ΔMAE| < negligible_delta_mae; needs a pretrained encoder."""
    claim = "Occluding the image barely matters"
    if "occluded_image" not in rows:
        return _not_run(claim, "occluded_image")
    row = rows["occluded_image"]
    if not pretrained:
        return Finding(claim, Outcome.NOT_TESTABLE, _delta("occluded_image", row) + "; random image encoder")
    small = abs(row.delta_mae) < config.negligible_delta_mae
    holds = _contains_zero(row) or small
    why = (
        f"interval includes 0 or |ΔMAE| < {config.negligible_delta_mae:g}"
        if holds
        else f"interval excludes 0 and |ΔMAE| >= {config.negligible_delta_mae:g}"
    )
    return Finding(claim, Outcome.HOLDS if holds else Outcome.DOES_NOT_HOLD, f"{_delta('occluded_image', row)}; {why}")


def _removal_does_not_hurt(claim: str, key: str, rows: Mapping[str, RowResult], config: FindingsConfig) -> Finding:
    """Holds when the row's interval reaches 0 or below, or its ΔMAE is negligible."""
    row = rows[key]
    low, high = row.delta_mae_ci
    holds = low <= 0.0 or row.delta_mae < config.negligible_delta_mae
    why = (
        "removing it improves: interval below 0"
        if high < 0
        else "interval includes 0"
        if low <= 0
        else f"removing it hurts, by less than {config.negligible_delta_mae:g}"
        if holds
        else f"removing it hurts: interval above 0, ΔMAE >= {config.negligible_delta_mae:g}"
    )
    return Finding(claim, Outcome.HOLDS if holds else Outcome.DOES_NOT_HOLD, f"{_delta(key, row)}; {why}")


def removing_colour_does_not_hurt(rows: Mapping[str, RowResult], config: FindingsConfig) -> Finding:
    """Point colours are raw camera pixels, no encoder involved: testable with a random encoder too."""
    claim = "Point colour adds little (removing it does not hurt)"
    if "no_color" not in rows:
        return _not_run(claim, "no_color")
    return _removal_does_not_hurt(claim, "no_color", rows, config)


def image_branch_adds_little(rows: Mapping[str, RowResult], config: FindingsConfig, pretrained: bool) -> Finding:
    """As for colour, but needs a pretrained encoder."""
    claim = "The image branch (DINOv3 + FiLM) adds little"
    if "no_image_encoder" not in rows:
        return _not_run(claim, "no_image_encoder")
    if not pretrained:
        return Finding(
            claim, Outcome.NOT_TESTABLE, _delta("no_image_encoder", rows["no_image_encoder"]) + "; random image encoder"
        )
    return _removal_does_not_hurt(claim, "no_image_encoder", rows, config)


def noise_hurts_moderately(rows: Mapping[str, RowResult], config: FindingsConfig, pretrained: bool) -> Finding:
    """Holds when the interval is above 0 and ΔMAE <= moderate_max_delta_mae."""
    claim = "Input noise hurts moderately"
    if "noisy_inputs" not in rows:
        return _not_run(claim, "noisy_inputs")
    row = rows["noisy_inputs"]
    hurts, moderate = row.delta_mae_ci[0] > 0.0, row.delta_mae <= config.moderate_max_delta_mae
    why = (
        "it does not hurt: interval not above 0"
        if not hurts
        else f"ΔMAE within {config.moderate_max_delta_mae:g}"
        if moderate
        else f"ΔMAE above {config.moderate_max_delta_mae:g}: it hurts a lot"
    )
    caveat = "" if pretrained else "; the image part of this row is not testable (random image encoder)"
    return Finding(
        claim,
        Outcome.HOLDS if hurts and moderate else Outcome.DOES_NOT_HOLD,
        f"{_delta('noisy_inputs', row)}; {why}{caveat}",
    )


def beats_baselines(rows: Mapping[str, RowResult]) -> Finding:
    """The learned full model against the constant and geometric baselines (Δ = baseline - full)."""
    claim = "The learned full model beats both baselines"
    missing = [k for k in (REFERENCE_ROW, "constant", "geometric") if k not in rows]
    if missing:
        return _not_run(claim, *missing)
    full = rows[REFERENCE_ROW]
    parts, beaten = [f"full model MAE {full.mae:.4f}"], []
    for key in ("constant", "geometric"):
        row = rows[key]
        low, high = row.delta_mae_ci
        verdict = (
            "beaten"
            if low > 0
            else "better than the full model"
            if high < 0
            else "not distinguishable from the full model"
        )
        beaten.append(low > 0)
        parts.append(
            f"{ROW_LABELS[key]} MAE {row.mae:.4f}, baseline minus full {row.delta_mae:+.4f} "
            f"[{low:+.4f}, {high:+.4f}]: {verdict}"
        )
    return Finding(claim, Outcome.HOLDS if all(beaten) else Outcome.DOES_NOT_HOLD, "; ".join(parts))


def paper_findings(results: AblationResults, config: FindingsConfig) -> list[Finding]:
    """The paper's findings, then ours against the baselines; all NOT_TESTABLE without the full row."""
    return _findings(results.rows, results.image_encoder_pretrained, config)


def observed_cell_findings(results: AblationResults, config: FindingsConfig) -> list[Finding]:
    """The same findings decided on the observed cells (`AblationResults.observed_rows`)."""
    return _findings(results.observed_rows, results.image_encoder_pretrained, config)


def observed_cell_sentence(results: AblationResults, config: FindingsConfig) -> str | None:
    """One sentence naming the findings whose verdict differs on observed cells; None if none does."""
    if not results.observed_rows:
        return None
    changed = [
        (every, observed)
        for every, observed in zip(paper_findings(results, config), observed_cell_findings(results, config))
        if every.outcome is not observed.outcome
    ]
    if not changed:
        return None
    parts = [
        f"{observed.claim}: {observed.outcome.value} ({_deltas(results.observed_rows, observed.claim)}), "
        f"against {every.outcome.value} on all cells"
        for every, observed in changed
    ]
    return (
        "On the observed cells alone (labelled cells holding a LiDAR point of the clean frame) the verdict "
        "differs: " + "; ".join(parts) + "."
    )


# The rows whose ΔMAE decides each claim (the observed-cell sentence quotes them).
CLAIM_ROWS = {
    "Sparse points hurt most": ("sparse_pointcloud",),
    "Occluding the image barely matters": ("occluded_image",),
    "Point colour adds little (removing it does not hurt)": ("no_color",),
    "The image branch (DINOv3 + FiLM) adds little": ("no_image_encoder",),
    "Input noise hurts moderately": ("noisy_inputs",),
    "The learned full model beats both baselines": ("constant", "geometric"),
}


def _deltas(rows: Mapping[str, RowResult], claim: str) -> str:
    return (
        ", ".join(
            f"{ROW_LABELS[k]} ΔMAE {rows[k].delta_mae:+.4f} "
            f"[{rows[k].delta_mae_ci[0]:+.4f}, {rows[k].delta_mae_ci[1]:+.4f}]"
            for k in CLAIM_ROWS[claim]
            if k in rows
        )
        or "row not run"
    )


def _findings(rows: Mapping[str, RowResult], pretrained: bool, config: FindingsConfig) -> list[Finding]:
    findings = [
        sparse_hurts_most(rows),
        occlusion_barely_matters(rows, config, pretrained),
        removing_colour_does_not_hurt(rows, config),
        image_branch_adds_little(rows, config, pretrained),
        noise_hurts_moderately(rows, config, pretrained),
        beats_baselines(rows),
    ]
    if REFERENCE_ROW not in rows:
        return [Finding(f.claim, Outcome.NOT_TESTABLE, "row not run: " + ROW_LABELS[REFERENCE_ROW]) for f in findings]
    return findings


def findings_paragraph(results: AblationResults, config: FindingsConfig) -> str:
    findings = paper_findings(results, config)
    *paper, baselines = findings
    intro = (
        f"Decided from the paired {ci_label(results.bootstrap.alpha)} of each row's ΔMAE to our full model "
        "(row minus full; positive is worse)."
    )
    last = (
        "The learned full model beats both baselines"
        if baselines.outcome is Outcome.HOLDS
        else "The learned full model does NOT beat both baselines"
        if baselines.outcome is Outcome.DOES_NOT_HOLD
        else "Whether the learned full model beats the baselines is not testable"
    ) + f" ({baselines.evidence})."
    sentences = [intro, *(f.sentence() for f in paper)]
    if not results.image_encoder_pretrained:
        sentences.append(RANDOM_ENCODER_SENTENCE)
    elif results.image_encoder.get("caveat"):
        sentences.append(
            f"The image findings ran with the frozen {results.image_encoder.get('name')} encoder, "
            f"whose weights carry a caveat: {results.image_encoder['caveat']}."
        )
    if results.terrain_units_appearance_only:
        sentences.append(TERRAIN_SENTENCE)
    observed = observed_cell_sentence(results, config)
    return " ".join([*sentences, last, *([observed] if observed else [])])
