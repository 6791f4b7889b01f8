"""DVC stage `odometry`: KISS-ICP over every bag -> TUM poses, reports/odometry.json."""

import mlflow
from omegaconf import DictConfig

from marstrav.config import stage_main
from marstrav.odometry.stage import run_odometry_stage
from marstrav.tracking import stage_run


@stage_main
def main(cfg: DictConfig) -> None:
    with stage_run(cfg, "odometry", params=cfg.odometry):
        report = run_odometry_stage(cfg)
        for terrain, values in report["terrains"].items():
            mlflow.log_metrics({f"{terrain}.{k}": v for k, v in values["summary"].items()})


if __name__ == "__main__":
    main()
