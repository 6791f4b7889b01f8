"""Compose the real configs for training tests, shrunk to seconds on 2 cores."""

from __future__ import annotations

import pytest
import torch
from omegaconf import OmegaConf

from marstrav.config import CONF_DIR, compose
from marstrav.testing.config import TINY_ENCODER
from marstrav.testing.dataset import SYNTHETIC_GRID, make_synthetic_dataset

torch.set_num_threads(2)

VARIANTS = ("full", "no_color", "no_image_encoder")
# Groups train() needs; added with "+" until conf/config.yaml lists them itself.
TRAINING_DEFAULTS = {
    "train": "default",
    "trainer": "cpu",
    "datamodule": "default",
    "model": "default",
    "variants": "default",
}


def missing_defaults(trainer: str = "cpu") -> list[str]:
    listed = set()
    for entry in OmegaConf.load(CONF_DIR / "config.yaml").defaults:
        listed.update([entry] if isinstance(entry, str) else [str(key) for key in entry])
    added = [
        f"+{group}={option}"
        for group, option in TRAINING_DEFAULTS.items()
        if group not in listed and group != "trainer"
    ]
    return [*added, f"{'' if 'trainer' in listed else '+'}trainer={trainer}"]


def tiny_model(variant: str) -> list[str]:
    """A 20 x 20 grid network with ResNet-18 and a 2-layer, 32-wide DINOv3."""
    m = "model"  # every variant's architecture
    return [
        f"{m}.pillar_channels=16",
        f"{m}.fpn_channels=16",
        f"{m}.film_hidden_channels=16",
        f"{m}.head_channels=16",
        f"{m}.max_pillars=400",
    ]


def training_overrides(root, dataset, variant: str = "full", store=None, trainer: str = "cpu") -> list[str]:
    """Every output under `root`; the MLflow store under `store` (default: root).

    4 steps of batch 7 (2 per epoch of 14 frames), validated at steps 2 and 4, last.ckpt
    after every step in between too (steps 1, 3), so the resume tests meet both writers.
    """
    store = store or root
    return [
        *missing_defaults(trainer),
        f"variant={variant}",
        *[f"bev.{key}={value}" for key, value in SYNTHETIC_GRID.items()],
        *tiny_model(variant),
        *TINY_ENCODER,
        f"paths.data={root}/data",
        f"paths.reports={root}/reports",
        f"paths.figures={root}/reports/figures",
        f"paths.cache={root}/cache",
        f"tracking.uri=sqlite:///{store}/mlflow.db",
        f"tracking.artifact_root={store}/mlartifacts",
        "tracking.experiment=test",
        f"datamodule.dataset_dir={dataset}",
        "train.batch_size=7",
        "train.max_steps=4",
        "train.val_every_n_steps=2",
        "train.checkpoint_every_n_steps=1",
        "train.lr_schedule.warmup_steps=2",
        "train.figure_frames=1",
        "trainer.enable_progress_bar=false",
        "+trainer.enable_model_summary=false",
    ]


@pytest.fixture(scope="session")
def mlflow_store(tmp_path_factory):
    """One SQLite store for the session: creating its tables takes seconds."""
    return tmp_path_factory.mktemp("mlflow")


@pytest.fixture(scope="session")
def training_config(mlflow_store):
    """training_config(root, dataset, *overrides, variant="full") -> composed cfg."""

    def make(root, dataset, *overrides, variant="full"):
        return compose([*training_overrides(root, dataset, variant, mlflow_store), *overrides])

    return make


@pytest.fixture(scope="session")
def synthetic_dataset(tmp_path_factory):
    """24 frames (14 train, 5 val, 5 test) on a 20 x 20 grid, 32 x 32 px images."""
    return make_synthetic_dataset(tmp_path_factory.mktemp("dataset") / "dataset", n_frames=24, seed=0)


@pytest.fixture(scope="session")
def overrides_for(mlflow_store):
    """overrides_for(root, dataset, *extra, variant="full", trainer="cpu") -> override list."""

    def make(root, dataset, *extra, variant="full", trainer="cpu"):
        return [*training_overrides(root, dataset, variant, mlflow_store, trainer), *extra]

    return make
