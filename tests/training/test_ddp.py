"""The DDP trainer config: two CPU processes (gloo) through the real stage script."""

import json
import os
import subprocess
import sys

import mlflow
import pytest

from marstrav.config import REPO_ROOT


@pytest.mark.timeout(300)
def test_ddp_config_trains_on_two_gloo_processes(synthetic_dataset, overrides_for, mlflow_store, tmp_path):
    overrides = overrides_for(
        tmp_path,
        synthetic_dataset,
        "trainer.accelerator=cpu",
        "trainer.devices=2",
        "datamodule.embedding_cache_dir=null",
        "train.num_threads=1",
        variant="no_image_encoder",
        trainer="ddp",
    )
    env = {**os.environ, "OMP_NUM_THREADS": "1"}  # two processes on two cores
    done = subprocess.run(
        [sys.executable, str(REPO_ROOT / "pipelines/train.py"), *overrides],
        cwd=tmp_path,
        env=env,
        capture_output=True,
        text=True,
        timeout=280,
    )
    assert done.returncode == 0, done.stderr[-3000:]
    assert "Initializing distributed: GLOBAL_RANK: 1, MEMBER: 2/2" in done.stdout + done.stderr
    metrics = json.loads((tmp_path / "reports/metrics/train_no_image_encoder.json").read_text())
    # 14 train frames shared by 2 ranks: 7 each, one batch of 7 per epoch (1 process: 2),
    # so the 4-step budget spans 4 epochs; validated at steps 2 and 4.
    assert metrics["global_step"] == 4 and metrics["epochs"] == 4 and metrics["validation_checks"] == 2
    state = json.loads((tmp_path / "data/models/no_image_encoder/checkpoints/run.json").read_text())
    assert state["duration_s"] > 0  # the stage's duration: beside the run id, not in the metrics
    run = mlflow.tracking.MlflowClient(f"sqlite:///{mlflow_store}/mlflow.db").get_run(state["mlflow_run_id"])
    assert run.info.status == "FINISHED" and "val/mae" in run.data.metrics
