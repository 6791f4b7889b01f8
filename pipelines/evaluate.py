"""DVC stage `evaluate`: the ablation rows and baselines on the test routes."""

import os

# Before torch loads OpenMP: idle threads sleep instead of spinning. On a shared machine
# spinning threads get descheduled mid-barrier: 2 threads ran the rows ~9x slower than 1.
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

import mlflow  # noqa: E402
from omegaconf import DictConfig  # noqa: E402

from marstrav.config import stage_main  # noqa: E402
from marstrav.evaluation.stage import TRAINED_ROWS, run_evaluate_stage  # noqa: E402
from marstrav.layout import Layout  # noqa: E402
from marstrav.tracking import stage_run  # noqa: E402
from marstrav.training.run_state import read_run_state  # noqa: E402


def _model_runs(cfg: DictConfig) -> dict[str, str]:
    """MLflow run ids of the trained variants (each one's checkpoints/run.json), so the
    evaluation links to them; a variant without run.json gets no tag."""
    runs = {}
    for variant in TRAINED_ROWS:
        run_id = read_run_state(Layout.from_paths(cfg.paths).run_state(variant)).get("mlflow_run_id")
        if run_id:
            runs[f"model_run.{variant}"] = run_id
    return runs


@stage_main
def main(cfg: DictConfig) -> None:
    with stage_run(cfg, "evaluate", params=cfg.eval, tags=_model_runs(cfg)):
        results = run_evaluate_stage(cfg)
        for row, result in results.rows.items():
            mlflow.log_metrics({f"{row}.mae": result.mae, f"{row}.mse": result.mse})
        for row, result in results.observed_rows.items():
            mlflow.log_metrics({f"{row}.mae_observed": result.mae, f"{row}.mse_observed": result.mse})
        for name in ("ablation", "evaluate"):
            mlflow.log_artifact(str(Layout.from_paths(cfg.paths).metrics(name)))


if __name__ == "__main__":
    main()
