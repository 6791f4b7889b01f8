"""DVC stage `evaluate`: the ablation rows and baselines on the test routes."""

import json
from pathlib import Path

import mlflow
from omegaconf import DictConfig

from marstrav.config import stage_main
from marstrav.evaluation.stage import TRAINED_ROWS, run_evaluate_stage
from marstrav.tracking import stage_run


def _model_runs(cfg: DictConfig) -> dict[str, str]:
    """MLflow run ids of the trained variants, so the evaluation links to them."""
    runs = {}
    for variant in TRAINED_ROWS:
        path = Path(cfg.train.metrics_dir) / f"train_{variant}.json"
        if path.is_file():
            run_id = json.loads(path.read_text()).get("mlflow_run_id")
            if run_id:
                runs[f"model_run.{variant}"] = run_id
    return runs


@stage_main
def main(cfg: DictConfig) -> None:
    with stage_run(cfg, "evaluate", params=cfg.eval, tags=_model_runs(cfg)):
        results = run_evaluate_stage(cfg)
        for row, result in results.rows.items():
            mlflow.log_metrics({f"{row}.mae": result.mae, f"{row}.mse": result.mse})
        mlflow.log_artifact(str(Path(cfg.paths.reports) / "metrics" / "ablation.json"))


if __name__ == "__main__":
    main()
