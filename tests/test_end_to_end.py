"""The whole pipeline on the smoke experiment, through DVC (slow: several minutes).

Checks that the table holds the paper's six rows and our two baselines with the
paper's numbers beside them, that the metrics equal a recomputation from the saved
predictions, and that a second `dvc repro` does nothing."""

import json

import numpy as np
import pytest

from marstrav.data.shards import ShardedDataset
from marstrav.evaluation.results import ROW_LABELS
from marstrav.reporting.tables import PAPER_ABLATION

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def project(tmp_path_factory, project_copy):
    root = tmp_path_factory.mktemp("e2e")
    run = project_copy(root, timeout_s=3000)
    run("dvc", "repro")
    return root, run


def test_table_has_every_row_with_the_papers_numbers(project):
    root, _ = project
    text = (root / "reports/ablation.md").read_text()
    for row, label in ROW_LABELS.items():
        assert label in text, row
    for mae, mse in PAPER_ABLATION.values():
        assert f"{mae:.4f}" in text and f"{mse:.4f}" in text
    csv = (root / "reports/ablation.csv").read_text().splitlines()
    assert len(csv) == 1 + len(ROW_LABELS)


def test_metrics_match_a_recomputation_from_saved_predictions(project):
    root, _ = project
    results = json.loads((root / "reports/metrics/ablation.json").read_text())
    test = ShardedDataset(root / "data/dataset", split="test")
    labels = np.stack([test[i].label for i in range(len(test))]).astype(np.float64)
    masks = np.stack([test[i].mask for i in range(len(test))])
    for row, result in results["rows"].items():
        predicted = np.load(root / "data/eval/predictions" / f"{row}.npy").astype(np.float64)
        err = (predicted - labels)[masks]
        # predictions are stored as float16: agree to its precision
        assert result["mae"] == pytest.approx(np.abs(err).mean(), abs=1e-3), row
        assert result["mse"] == pytest.approx((err**2).mean(), abs=1e-3), row
        assert result["n_cells"] == int(masks.sum())


def test_second_repro_does_nothing(project):
    _, run = project
    assert "Running stage" not in run("dvc", "repro")


def test_each_variant_is_registered_and_its_model_predicts_what_evaluation_did(project, monkeypatch):
    """models:/marstrav-costmap@<variant> after `dvc repro`: the first test frame's costmap is
    the evaluate stage's stored prediction of it (float16 there)."""
    import mlflow

    from marstrav.data.datamodule import FrameSamples, collate_frames

    root, _ = project
    monkeypatch.chdir(root)  # the logged config's encoder cache, data/encoders, is relative to the checkout
    mlflow.set_tracking_uri(f"sqlite:///{root}/mlflow.db")
    batch = collate_frames([FrameSamples(ShardedDataset(root / "data/dataset", split="test"))[0]])
    for variant in ("full", "no_color", "no_image_encoder"):
        version = mlflow.MlflowClient().get_model_version_by_alias("marstrav-costmap", variant)
        assert version.tags["variant"] == variant
        model = mlflow.pyfunc.load_model(f"models:/marstrav-costmap@{variant}")
        inputs = {"points": batch.points.numpy(), "point_valid": batch.point_valid.numpy()}
        if variant != "no_image_encoder":
            inputs["image"] = batch.image.numpy()
        costmap = model.predict(inputs)
        evaluated = np.load(root / "data/eval/predictions" / f"{variant}.npy")[0].astype(np.float32)
        assert costmap.shape == (1, *evaluated.shape)
        np.testing.assert_allclose(costmap[0], evaluated, atol=2e-3)
