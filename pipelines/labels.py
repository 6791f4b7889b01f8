"""DVC stage `labels`: IMU TC per cell of every bag -> normalised BGK maps, reports/labels.json."""

import json

import mlflow
from omegaconf import DictConfig

from marstrav.config import stage_main
from marstrav.labels.stage import run_labels_stage
from marstrav.layout import Layout
from marstrav.tracking import stage_run


@stage_main
def main(cfg: DictConfig) -> None:
    with stage_run(cfg, "labels", params=cfg.labels):
        report = run_labels_stage(cfg)
        metrics = json.loads(Layout.from_paths(cfg.paths).metrics("labels").read_text())  # duration, bags, cells
        mlflow.log_metrics(
            {**metrics, "normalizer.lo": report["normalizer"]["lo"], "normalizer.hi": report["normalizer"]["hi"]}
        )


if __name__ == "__main__":
    main()
