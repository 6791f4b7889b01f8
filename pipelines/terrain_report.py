"""DVC stage `terrain_report`: reports/terrain.json from every terrain's meta.json."""

from omegaconf import DictConfig

from marstrav.config import stage_main
from marstrav.terrain.stage import write_terrain_report


@stage_main
def main(cfg: DictConfig) -> None:
    write_terrain_report(cfg)


if __name__ == "__main__":
    main()
