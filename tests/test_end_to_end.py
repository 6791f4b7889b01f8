"""The whole pipeline on the smoke experiment, through DVC (slow: several minutes).

Checks that the table holds the paper's six rows and our two baselines with the
paper's numbers beside them, that the metrics equal a recomputation from the saved
predictions, and that a second `dvc repro` does nothing."""

import json
import shutil
import sys

import numpy as np
import pytest

from marstrav.data.shards import ShardedDataset
from marstrav.reporting.tables import PAPER_ABLATION, ROW_LABELS

pytestmark = pytest.mark.slow


def _project(tmp_path):
    import os
    import subprocess
    from pathlib import Path

    from marstrav.config import REPO_ROOT

    for name in ["conf", "pipelines", "src", "dvc.yaml", ".dvc/config", ".dvcignore"]:
        source, target = REPO_ROOT / name, tmp_path / name
        target.parent.mkdir(parents=True, exist_ok=True)
        if source.is_dir():
            shutil.copytree(source, target, ignore=shutil.ignore_patterns("__pycache__"))
        else:
            shutil.copy(source, target)
    (tmp_path / ".gitignore").write_text("/data/\nmlflow.db*\nmlartifacts/\n")
    env = dict(os.environ, PATH=f"{Path(sys.executable).parent}:{os.environ['PATH']}",
               GIT_AUTHOR_NAME="t", GIT_AUTHOR_EMAIL="t@t", GIT_COMMITTER_NAME="t", GIT_COMMITTER_EMAIL="t@t")

    def run(*args):
        result = subprocess.run(list(args), cwd=tmp_path, env=env, capture_output=True, text=True, timeout=3000)
        assert result.returncode == 0, f"{args}: {result.stdout[-4000:]}\n{result.stderr[-4000:]}"
        return result.stdout + result.stderr

    run(sys.executable, "-m", "marstrav.config", "compose", "--out", "params.yaml", "experiment=smoke")
    run("git", "init", "-q")
    run("git", "add", "-A")
    run("git", "commit", "-qm", "init")
    return run


@pytest.fixture(scope="module")
def project(tmp_path_factory):
    root = tmp_path_factory.mktemp("e2e")
    run = _project(root)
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
