"""DVC stage `labels`: IMU TC per cell of every bag -> normalised BGK maps, reports/labels.json."""

from omegaconf import DictConfig

from marstrav.config import stage_main
from marstrav.labels.stage import run_labels_stage
from marstrav.tracking import stage_run


@stage_main
def main(cfg: DictConfig) -> None:
    with stage_run(cfg, "labels", params=cfg.labels):
        run_labels_stage(cfg)


if __name__ == "__main__":
    main()
