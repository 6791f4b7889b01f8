"""DVC stage `terrain@<name>`: HiRISE or procedural Mars terrain -> data/terrain/<name>/.

python pipelines/terrain.py                                  # every configured terrain
python pipelines/terrain.py terrain=hirise terrain.path=DTEEC_..._U01.IMG
python pipelines/terrain.py -m terrain=plains,rocky          # a Hydra sweep
"""

import mlflow
from omegaconf import DictConfig

from marstrav.config import stage_main
from marstrav.terrain.stage import run_terrain_stage, selected_terrains
from marstrav.tracking import stage_run


@stage_main
def main(cfg: DictConfig) -> None:
    with stage_run(cfg, "terrain", params={k: v for k, v in selected_terrains(cfg).items()}):
        for name, stats in run_terrain_stage(cfg).items():
            mlflow.log_metrics(
                {f"{name}.rms_slope_deg": stats["rms_slope_deg"], f"{name}.duration_s": stats["duration_s"]}
            )


if __name__ == "__main__":
    main()
