"""The simulator's typed config sections, read once before anything is planned or driven."""

from __future__ import annotations

from omegaconf import DictConfig


def sim_configs(cfg: DictConfig) -> tuple:
    """(sim, rover, sensors, collect) as typed configs, before anything is planned or written.

    A bad value (``sensors.lidar.points_per_s=0``) then fails in one line naming the
    key, not in a worker process after routes.json exists.
    """
    from marstrav.config_types import to_typed
    from marstrav.configs.sim import CollectConfig, RoverConfig, SensorsConfig, WorldConfig

    return (
        to_typed(cfg.sim, WorldConfig, "sim"),
        to_typed(cfg.rover, RoverConfig, "rover"),
        to_typed(cfg.sensors, SensorsConfig, "sensors"),
        to_typed(cfg.collect, CollectConfig, "collect"),
    )
