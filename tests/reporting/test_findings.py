"""The findings text follows the numbers: paper-like numbers, reversed numbers, random encoder."""

import dataclasses

import pytest

from marstrav.config_types import to_typed
from marstrav.evaluation.results import AblationResults, RowResult
from marstrav.reporting.findings import (
    RANDOM_ENCODER_SENTENCE,
    TERRAIN_SENTENCE,
    FindingsConfig,
    Outcome,
    findings_paragraph,
    paper_findings,
)
from marstrav.testing.config import typed_config

FULL_MAE = 0.0775


def row(delta, half_width=0.002):
    """A row whose paired ΔMAE interval is delta +- half_width."""
    mae = FULL_MAE + delta
    return RowResult(
        mae,
        (mae - 0.01, mae + 0.01),
        mae**2,
        (0.0, 1.0),
        delta,
        (delta - half_width, delta + half_width),
        0.0,
        (0.0, 0.0),
        1000,
        10,
    )


def results(deltas, pretrained=True, appearance_only=True):
    return AblationResults(
        {k: row(*v) if isinstance(v, tuple) else row(v) for k, v in deltas.items()},
        pretrained,
        typed_config("eval.bootstrap"),
        terrain_units_appearance_only=appearance_only,
    )


# The paper's deltas (Table "Ablation results"), with our baselines well behind.
PAPER_LIKE = {
    "full": (0.0, 0.0),
    "no_color": -0.0138,
    "no_image_encoder": (-0.0006, 0.003),
    "occluded_image": (0.0, 0.001),
    "sparse_pointcloud": 0.014,
    "noisy_inputs": 0.0085,
    "constant": 0.05,
    "geometric": 0.02,
}
# Reversed: sparse improves, occlusion and the image branch matter a lot, colour helps,
# noise hurts far more than moderately, and the constant predictor is better than the model.
REVERSED = {
    "full": (0.0, 0.0),
    "no_color": 0.02,
    "no_image_encoder": 0.03,
    "occluded_image": 0.03,
    "sparse_pointcloud": -0.01,
    "noisy_inputs": 0.05,
    "constant": -0.01,
    "geometric": (0.001, 0.004),
}

CLAIMS = (
    "Sparse points hurt most",
    "Occluding the image barely matters",
    "Point colour adds little (removing it does not hurt)",
    "The image branch (DINOv3 + FiLM) adds little",
    "Input noise hurts moderately",
    "The learned full model beats both baselines",
)


def outcomes(res, config=typed_config("eval.findings")):
    return [f.outcome for f in paper_findings(res, config)]


def test_paper_like_numbers_reproduce_every_finding():
    assert outcomes(results(PAPER_LIKE)) == [Outcome.HOLDS] * 6
    text = findings_paragraph(results(PAPER_LIKE), typed_config("eval.findings"))
    for claim in CLAIMS[:5]:
        assert f"{claim}" in text
    assert "Sparse points hurt most: holds (ΔMAE +0.0140 [+0.0120, +0.0160], paper +0.0140" in text
    assert "The learned full model beats both baselines (" in text


def test_reversed_numbers_flip_every_finding_and_the_text():
    assert outcomes(results(REVERSED)) == [Outcome.DOES_NOT_HOLD] * 6
    text = findings_paragraph(results(REVERSED), typed_config("eval.findings"))
    for claim in CLAIMS[:5]:
        assert f"{claim}: does not hold" in text and f"{claim}: holds" not in text
    assert "The learned full model does NOT beat both baselines" in text
    assert "better than the full model" in text  # the constant predictor
    assert "not distinguishable from the full model" in text  # the geometric costmap


def test_without_pretrained_weights_the_image_findings_are_not_testable():
    res = results(PAPER_LIKE, pretrained=False)
    found = dict(zip(CLAIMS, outcomes(res)))
    assert found["Occluding the image barely matters"] is Outcome.NOT_TESTABLE
    assert found["The image branch (DINOv3 + FiLM) adds little"] is Outcome.NOT_TESTABLE
    assert found["Sparse points hurt most"] is Outcome.HOLDS  # geometry-only findings still decided
    text = findings_paragraph(res, typed_config("eval.findings"))
    assert RANDOM_ENCODER_SENTENCE in text
    assert "Occluding the image barely matters: not testable" in text
    assert "the image part of this row is not testable" in text
    assert RANDOM_ENCODER_SENTENCE not in findings_paragraph(
        results(PAPER_LIKE, pretrained=True), typed_config("eval.findings")
    )


def test_terrain_sentence_follows_the_flag():
    assert TERRAIN_SENTENCE in findings_paragraph(results(PAPER_LIKE), typed_config("eval.findings"))
    assert TERRAIN_SENTENCE not in findings_paragraph(
        results(PAPER_LIKE, appearance_only=False), typed_config("eval.findings")
    )


def test_thresholds_from_config_decide_the_borderline_cases():
    config = typed_config("eval.findings")
    assert config == FindingsConfig(negligible_delta_mae=0.002, moderate_max_delta_mae=0.02)
    # Occlusion significant but tiny: barely matters under 0.002, not under 0.0005.
    borderline = results({**PAPER_LIKE, "occluded_image": (0.001, 0.0005)})
    assert outcomes(borderline, config)[1] is Outcome.HOLDS
    assert outcomes(borderline, typed_config("eval.findings", negligible_delta_mae=0.0005))[1] is Outcome.DOES_NOT_HOLD
    with pytest.raises(ValueError, match=r"^eval\.findings\.negligible: Key 'negligible' not in 'FindingsConfig'$"):
        to_typed({"negligible": 0.1}, FindingsConfig, "eval.findings")


def test_missing_rows_are_not_testable():
    res = results({"full": (0.0, 0.0), "sparse_pointcloud": 0.014})
    found = dict(zip(CLAIMS, outcomes(res)))
    assert found["Sparse points hurt most"] is Outcome.HOLDS
    assert found["Point colour adds little (removing it does not hurt)"] is Outcome.NOT_TESTABLE
    assert found["The learned full model beats both baselines"] is Outcome.NOT_TESTABLE
    assert "row not run: Constant predictor (ours), Geometric costmap (ours)" in findings_paragraph(
        res, typed_config("eval.findings")
    )


def with_observed(all_cells, observed_cells):
    res = results(all_cells)
    return AblationResults(res.rows, True, res.bootstrap, observed_rows=results(observed_cells).rows)


def test_a_verdict_that_differs_on_observed_cells_gets_one_sentence():
    # On observed cells sparse improves (REVERSED's -0.01); everything else as on all cells.
    res = with_observed(PAPER_LIKE, {**PAPER_LIKE, "sparse_pointcloud": -0.01})
    assert outcomes(res) == [Outcome.HOLDS] * 6  # the verdicts stay those of all cells
    text = findings_paragraph(res, typed_config("eval.findings"))
    assert text.endswith(
        "On the observed cells alone (labelled cells holding a LiDAR point of the clean frame) the verdict differs: "
        "Sparse points hurt most: does not hold (Sparse Point Cloud (test) ΔMAE -0.0100 [-0.0120, -0.0080]), "
        "against holds on all cells."
    )
    assert text.count("On the observed cells alone") == 1
    both = findings_paragraph(
        with_observed(PAPER_LIKE, {**PAPER_LIKE, "sparse_pointcloud": -0.01, "constant": -0.01}),
        typed_config("eval.findings"),
    )
    assert (
        "; The learned full model beats both baselines: does not hold (Constant predictor (ours) ΔMAE -0.0100 "
        "[-0.0120, -0.0080], Geometric costmap (ours) ΔMAE +0.0200 [+0.0180, +0.0220]), against holds on all "
        "cells."
    ) in both


def test_no_observed_sentence_when_the_verdicts_agree_or_are_missing():
    assert "observed cells" not in findings_paragraph(
        with_observed(PAPER_LIKE, PAPER_LIKE), typed_config("eval.findings")
    )
    assert "observed cells" not in findings_paragraph(results(PAPER_LIKE), typed_config("eval.findings"))


def test_every_claim_names_the_rows_that_decide_it():
    from marstrav.reporting.findings import CLAIM_ROWS

    assert (
        [f.claim for f in paper_findings(results(PAPER_LIKE), typed_config("eval.findings"))]
        == list(CLAIM_ROWS)
        == list(CLAIMS)
    )


def test_a_pretrained_encoder_decides_the_image_findings_and_keeps_its_caveat():
    encoder = {"name": "dinov2_s14_pkg", "pretrained": True, "caveat": "may be fine-tuned for saliency"}
    res = dataclasses.replace(results(PAPER_LIKE), image_encoder=encoder)
    found = dict(zip(CLAIMS, outcomes(res)))
    assert found["Occluding the image barely matters"] is Outcome.HOLDS  # paper-like: [-0.001, +0.001]
    assert found["The image branch (DINOv3 + FiLM) adds little"] is Outcome.HOLDS
    text = findings_paragraph(res, typed_config("eval.findings"))
    assert "not testable" not in text
    assert (
        "The image findings ran with the frozen dinov2_s14_pkg encoder, whose weights carry a caveat: "
        "may be fine-tuned for saliency."
    ) in text
