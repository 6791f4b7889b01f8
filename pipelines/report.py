"""DVC stage `report` (and `make report`): reports/ablation.md/.csv and figures from
the stored metrics alone, in seconds."""

from omegaconf import DictConfig

from marstrav.config import stage_main
from marstrav.reporting.report import write_report


@stage_main
def main(cfg: DictConfig) -> None:
    write_report(cfg)


if __name__ == "__main__":
    main()
