"""DVC stage `simulate@<terrain>`: MuJoCo rover on a terrain -> one ROS 2 bag per segment.

    python pipelines/simulate.py only=rocky
    python pipelines/simulate.py -m hydra/launcher=joblib only=rocky \
        collect.shard.index=0,1 collect.shard.count=2        # two shards, same bags
"""

import mlflow
from omegaconf import DictConfig

import marstrav.sim  # noqa: F401  (headless GL before mujoco loads)
from marstrav.config import stage_main
from marstrav.sim.stage import run_simulate_stage
from marstrav.tracking import stage_run


@stage_main
def main(cfg: DictConfig) -> None:
    with stage_run(cfg, "simulate", params={k: cfg[k] for k in ("sim", "rover", "sensors", "routes", "collect")}):
        for name, metrics in run_simulate_stage(cfg).items():
            mlflow.log_metrics({f"{name}.{k}": v for k, v in metrics.items() if isinstance(v, (int, float))})


if __name__ == "__main__":
    main()
