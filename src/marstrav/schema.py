"""The config schema: what `conf/` must compose to, as typed dataclasses.

Composition itself checks it: ``conf/config.yaml`` names ``marstrav_schema`` first in
its defaults list, so every group and experiment file, and every override
(``make params``, ``dvc exp run -S key=value``, a stage's command line), merges onto
these dataclasses, and an unknown key or a value of the wrong type (``abc`` for a
float, ``maybe`` for a bool) fails there, before any stage runs. DVC composes in its
own process, which never imports marstrav: Hydra's plugin scan imports
``hydra_plugins.marstrav_schema`` there, which calls `register`. Stages that run from
``params.yaml`` (a plain resolved YAML) merge it onto the same schema at start
(`marstrav.config.validated`).

Sections a code path builds objects from are typed by that code's own config
dataclass (one definition, no defaults: every value is in conf/). Sections that are
``_target_`` nodes for ``hydra.utils.instantiate`` (topics, routes, model, variants, terrains,
trainer, datamodule, loss, image_encoder) or that other code owns (paths, tracking,
label_quality) are open mappings here: instantiate checks them against their
constructor. Only light modules are imported (numpy at most): the plugin scan runs
in every composing process.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Dict, Optional

from marstrav.bev_grid import BevGrid
from marstrav.configs.data import AugmentConfig, DatasetConfig
from marstrav.configs.evaluation import EvalConfig
from marstrav.configs.labels import LabelsConfig
from marstrav.configs.navigate import NavigateConfig
from marstrav.configs.odometry import OdometryConfig
from marstrav.configs.sim import CollectConfig, RoverConfig, SensorsConfig, WorldConfig

SCHEMA_NAME = "marstrav_schema"


@dataclass
class TrainConfig:
    """``conf/train`` (read by marstrav.training; augment by marstrav.data)."""

    seed: int
    num_threads: Optional[int]
    optimizer: Any  # a _partial_ _target_ (torch.optim.*)
    lr_schedule: Any  # a _partial_ _target_
    batch_size: int
    max_steps: int
    max_epochs: Optional[int]
    val_every_n_steps: int
    patience_checks: Optional[int]
    checkpoint_every_n_steps: int
    weight_averaging: Any  # null or {decay, start_step}
    figure_frames: int
    augment: AugmentConfig


@dataclass
class WorldSizeConfig:
    """``world``: size of each terrain and the simulator's grid resolution."""

    extent_m: float
    resolution_m: float


@dataclass
class MarstravConfig:
    """The root: every top-level key of the composition, in params.yaml's order."""

    paths: Dict[str, Any]
    tracking: Dict[str, Any]
    bev: BevGrid
    topics: Dict[str, Any]
    sim: WorldConfig
    rover: RoverConfig
    sensors: SensorsConfig
    routes: Dict[str, Any]
    collect: CollectConfig
    odometry: OdometryConfig
    labels: LabelsConfig
    label_quality: Dict[str, Any]
    dataset: DatasetConfig
    image_encoder: Any
    model: Dict[str, Any]  # the one architecture (conf/model)
    variants: Dict[str, Dict[str, Any]]  # each variant's delta over it (conf/variants)
    variant: str
    train: TrainConfig
    trainer: Dict[str, Any]
    datamodule: Dict[str, Any]
    loss: Dict[str, Any]
    eval: EvalConfig
    navigate: NavigateConfig
    terrains: Dict[str, Any]
    seed: int
    experiment_name: str
    only: Optional[str]
    world: WorldSizeConfig
    # No group file: chosen on the command line only (terrain=hirise terrain.path=FILE).
    terrain: Any = None


def _negate(value: float) -> float:
    return -float(value)


def register() -> None:
    """Put the schema into Hydra's ConfigStore and the ``marstrav.neg`` resolver into OmegaConf.

    Idempotent; called by Hydra's plugin scan (hydra_plugins.marstrav_schema) and by
    `marstrav.config` before it composes.
    """
    from hydra.core.config_store import ConfigStore
    from omegaconf import OmegaConf

    # conf/labels writes gravity as ${marstrav.neg:${sim.gravity_mps2}}: one value, in conf/sim.
    if not OmegaConf.has_resolver("marstrav.neg"):
        OmegaConf.register_new_resolver("marstrav.neg", _negate)
    ConfigStore.instance().store(name=SCHEMA_NAME, node=MarstravConfig)
