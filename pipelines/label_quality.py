"""DVC stage `label_quality`: do the labels repeat, measure terrain, and can the inputs see
them? -> reports/label_quality.json, reports/figures/label_quality.png."""

from omegaconf import DictConfig

from marstrav.config import stage_main
from marstrav.labels.quality_stage import run_label_quality_stage
from marstrav.tracking import stage_run


@stage_main
def main(cfg: DictConfig) -> None:
    with stage_run(cfg, "label_quality", params=cfg.label_quality):
        run_label_quality_stage(cfg)


if __name__ == "__main__":
    main()
