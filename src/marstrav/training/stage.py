"""The train stage (paper, "Training and Optimization"): Lightning + MLflow.

`train(cfg)` is the stage: a short list of named steps, below; the LightningModule is
`training.module`, its callbacks `training.callbacks`; checkpoint weights are
`models.checkpoint`'s.

The budget is a number of optimiser steps (`train.max_steps`), never wall-clock time,
and validation runs every `train.val_every_n_steps` steps: a run's metrics depend on
its config and seed only. On the CPU it is bit-for-bit repeatable (fixed thread
count, deterministic algorithms); run-specific facts (MLflow run id, duration) live
in run.json beside the checkpoints, not in the metrics file.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import logging
import shutil
import zipfile
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import NamedTuple

import lightning as L
import torch
from hydra.utils import instantiate
from lightning.pytorch.callbacks import Callback, EarlyStopping, LearningRateMonitor, ModelCheckpoint
from lightning.pytorch.loggers import MLFlowLogger
from lightning.pytorch.utilities import rank_zero_only
from omegaconf import DictConfig, OmegaConf

from marstrav.bev_grid import grid_mismatch
from marstrav.data.datamodule import CostmapDataModule
from marstrav.data.shards import INDEX_NAME, read_index
from marstrav.errors import InputError
from marstrav.io.files import atomic_path, write_json
from marstrav.layout import Layout
from marstrav.models.checkpoint import read_checkpoint
from marstrav.models.costmap_net import CostmapNet
from marstrav.models.variants import variant_config
from marstrav.tracking import artifact_location, flatten, run_tags, stage_run_name, tracking_uri
from marstrav.training.callbacks import StepCheckpoint, ValidateLastStep, ValidationCurves, weight_averaging
from marstrav.training.figure import save_validation_costmaps
from marstrav.training.module import CostmapModule

log = logging.getLogger(__name__)


def train(cfg: DictConfig, extra_callbacks: Sequence[Callback] = ()) -> dict:
    """Trains `models[variant]` on the dataset; returns the final metrics.

    Resumes from last.ckpt when the checkpoints were made by the same recipe (model,
    loss, optimizer, lr schedule and step budget, augmentation, data); the validation
    interval, patience and epoch bound may differ.
    """
    _check_inputs(cfg)
    with _torch_flags_restored():
        _fix_threads(cfg.train.get("num_threads"))
        L.seed_everything(cfg.train.seed, workers=True)
        network = _network(cfg)
        datamodule = _datamodule(cfg, network)
        label_mean = datamodule.train_label_mean()
        network.head.start_at(label_mean)  # step 0 predicts the best constant, not sigmoid(~0) = 0.5
        module = CostmapModule(
            network, instantiate(cfg.loss), instantiate(cfg.train.optimizer), instantiate(cfg.train.get("lr_schedule"))
        )
        paths = run_paths(cfg)
        fingerprint = _run_fingerprint(cfg, datamodule)
        resume_ckpt, run_id = _resume_point(paths.checkpoints, fingerprint)
        logger = _logger(cfg, network, datamodule, run_id)
        trainer = _trainer(cfg, paths, _callbacks(cfg, paths) + list(extra_callbacks), logger)
        _start_run(cfg, trainer, logger, paths, fingerprint, resumed=resume_ckpt is not None)
        trainer.fit(module, datamodule=datamodule, ckpt_path=resume_ckpt)
        return _finish(cfg, paths, trainer, module, datamodule, logger, label_mean)


class RunPaths(NamedTuple):
    """Where one variant's training writes (the variant is a command-line choice)."""

    output: Path  # curves.csv, curves.json
    checkpoints: Path  # best.ckpt, last.ckpt, run.json
    metrics_file: Path
    figure_file: Path
    curves_file: Path  # a copy of curves.csv beside the metrics, in git: `dvc plots` draws it
    run_state: Path  # run.json


def training_layout(cfg: DictConfig) -> Layout:
    """The layout training writes to: conf/paths', except in a Hydra multirun (`-m`),
    where each job writes its models, metrics and figures under its own job folder
    (<hydra.sweep.dir>/<job number>/), so the jobs of a sweep do not overwrite each
    other or the DVC run's outputs. The dataset and encoders are read from conf/paths."""
    layout = Layout.from_paths(cfg.paths)
    job_dir = _multirun_job_dir()
    if job_dir is None:
        return layout
    return dataclasses.replace(layout, data=job_dir, reports=job_dir, figures=job_dir / "figures")


def _multirun_job_dir() -> Path | None:
    from hydra.core.hydra_config import HydraConfig
    from hydra.types import RunMode

    if not HydraConfig.initialized() or HydraConfig.get().mode != RunMode.MULTIRUN:
        return None
    return Path(HydraConfig.get().runtime.output_dir)


def run_paths(cfg: DictConfig, variant: str | None = None) -> RunPaths:
    """The files of `variant` (default: cfg.variant), e.g. for evaluation to find best.ckpt."""
    variant = variant or cfg.variant
    layout = training_layout(cfg)
    return RunPaths(
        layout.model_dir(variant),
        layout.checkpoints_dir(variant),
        layout.metrics(f"train_{variant}"),
        layout.figure(f"train_costmaps_{variant}"),
        layout.curves_plot(variant),
        layout.run_state(variant),
    )


def variant_model_config(cfg: DictConfig) -> DictConfig:
    """The network config of the variant being trained (`models.variants.variant_config`)."""
    return variant_config(cfg, cfg.variant)


def _check_inputs(cfg: DictConfig) -> None:
    """Bad variant, dataset or budget: one line now, before building anything."""
    variant_model_config(cfg)
    read_index(Path(cfg.datamodule.dataset_dir))
    for key in ("max_steps", "val_every_n_steps", "checkpoint_every_n_steps"):
        value = cfg.train.get(key)
        if not isinstance(value, int) or value < 1:
            raise InputError("config", f"train.{key} must be a positive number of optimiser steps, got {value!r}")
    warmup = (cfg.train.get("lr_schedule") or {}).get("warmup_steps", 0)
    if not isinstance(warmup, int) or not 0 <= warmup <= cfg.train.max_steps:
        raise InputError(
            "config",
            f"train.lr_schedule.warmup_steps must lie in 0 .. train.max_steps ({cfg.train.max_steps}), got {warmup!r}",
        )


def _fix_threads(num_threads: int | None) -> None:
    """torch's CPU thread count from config: reductions split by thread, so it sets the bits."""
    if num_threads is None:
        return
    torch.set_num_threads(num_threads)
    if torch.get_num_interop_threads() != num_threads:
        try:  # allowed once per process, before any inter-op work; it does not change results
            torch.set_num_interop_threads(num_threads)
        except RuntimeError:
            log.debug("inter-op threads stay at %d", torch.get_num_interop_threads())


def _network(cfg: DictConfig) -> CostmapNet:
    network = instantiate(variant_model_config(cfg))
    if network.image_encoder_pretrained is False:
        log.warning(
            "!!! variant %s trains with a RANDOM-INIT image encoder (image_encoder=random): "
            "its image features carry no pretrained semantics; the MLflow run is tagged "
            "image_encoder_pretrained=false !!!",
            cfg.variant,
        )
    return network


def _datamodule(cfg: DictConfig, network: CostmapNet) -> CostmapDataModule:
    dataset_dir = Path(cfg.datamodule.dataset_dir)
    mismatch = grid_mismatch(network.grid, read_index(dataset_dir)["bev_grid"])
    if mismatch:
        raise InputError(dataset_dir / INDEX_NAME, f"{mismatch}; rebuild the dataset or compose its bev")
    encoder = network.image_encoder if cfg.datamodule.get("embedding_cache_dir") else None
    return instantiate(cfg.datamodule, image_encoder=encoder)


def _run_fingerprint(cfg: DictConfig, datamodule: CostmapDataModule) -> str:
    """What a checkpoint depends on: all of cfg.train but when to validate or stop early and
    where files go (the layout, not cfg.train). max_steps is recipe: the lr schedule decays over it."""
    not_recipe = {"max_epochs", "val_every_n_steps", "patience_checks", "figure_frames"}

    def plain(node):  # resolved inside cfg, where its interpolations point
        return OmegaConf.to_container(node, resolve=True) if isinstance(node, DictConfig) else node

    recipe = {
        "data": datamodule.fingerprint(),
        "model": plain(variant_model_config(cfg)),
        "loss": plain(cfg.loss),
        "train": {k: plain(v) for k, v in cfg.train.items() if k not in not_recipe},
        "batch_size": cfg.datamodule.batch_size,
        "augment": plain(cfg.datamodule.augment),
    }
    return hashlib.sha256(json.dumps(recipe, sort_keys=True).encode()).hexdigest()


def _read_run_state_file(path: Path) -> dict:
    """run.json, or {} (start afresh) when it is unreadable: it only says what to resume."""
    try:
        state = json.loads(path.read_text())
    except (OSError, ValueError):
        log.warning("%s: unreadable; not resuming from it", path)
        return {}
    return state if isinstance(state, dict) else {}


def _resume_point(checkpoint_dir: Path, fingerprint: str) -> tuple[str | None, str | None]:
    """(last.ckpt, MLflow run id) when the checkpoints there match this run, else fresh."""
    last, state_file = checkpoint_dir / "last.ckpt", checkpoint_dir / "run.json"  # as Layout names them
    if last.is_file() and state_file.is_file():
        state = _read_run_state_file(state_file)
        if state.get("fingerprint") == fingerprint:
            # Lightning writes checkpoints atomically, but a disk or a copy can still cut
            # one short: resuming from it would fail on every rerun. Training is
            # deterministic, so starting afresh gives the same weights.
            if zipfile.is_zipfile(last):
                log.info("resuming from %s", last)
                return str(last), state.get("mlflow_run_id")
            log.warning("%s: truncated or corrupt (no zip directory); starting afresh", last)
    if checkpoint_dir.exists() and rank_zero_only.rank == 0:
        log.warning("%s holds no usable checkpoint of this config and dataset: starting afresh", checkpoint_dir)
        shutil.rmtree(checkpoint_dir)
    return None, None


def _logger(cfg: DictConfig, network: CostmapNet, datamodule: CostmapDataModule, run_id: str | None) -> MLFlowLogger:
    pretrained = network.image_encoder_pretrained
    tags = {
        **run_tags(cfg, "train"),
        "variant": cfg.variant,
        "input_data_hash": datamodule.fingerprint(),
        "image_encoder_pretrained": "none" if pretrained is None else str(pretrained).lower(),
    }
    if network.image_encoder is not None:
        tags["image_encoder"] = network.image_encoder.name
        tags["image_encoder_sha256"] = network.image_encoder.weights_sha256 or "none"
    return MLFlowLogger(
        experiment_name=cfg.tracking.experiment,
        run_name=stage_run_name(cfg, "train", cfg.variant),
        tracking_uri=tracking_uri(cfg),
        tags=tags,
        artifact_location=artifact_location(cfg),
        run_id=run_id,
        log_model=False,
    )


def _callbacks(cfg: DictConfig, paths: RunPaths) -> list[Callback]:
    # best.ckpt is the first ModelCheckpoint: trainer.checkpoint_callback. last.ckpt
    # comes from two unmonitored writers (after every validation check, and every n
    # steps in between), not from save_last, which Lightning 2.6 skips on checks that
    # set no new best. No version counter: both must overwrite the one file.
    best = ModelCheckpoint(
        dirpath=paths.checkpoints,
        filename="best",
        monitor="val/mae",
        mode="min",
        save_top_k=1,
        auto_insert_metric_name=False,
        enable_version_counter=False,
    )
    after_check = ModelCheckpoint(
        dirpath=paths.checkpoints, filename="last", save_top_k=1, enable_version_counter=False, every_n_epochs=1
    )  # on validation end
    between = StepCheckpoint(
        cfg.train.val_every_n_steps,
        dirpath=paths.checkpoints,
        filename="last",
        save_top_k=1,
        enable_version_counter=False,
        every_n_train_steps=cfg.train.checkpoint_every_n_steps,
    )
    callbacks = [
        *weight_averaging(cfg.train.get("weight_averaging")),
        best,
        after_check,
        between,
        ValidateLastStep(),
        ValidationCurves(paths.output),
        LearningRateMonitor(logging_interval="step"),
    ]
    if cfg.train.get("patience_checks") is not None:  # counts validation checks, not epochs
        callbacks.append(
            EarlyStopping(monitor="val/mae", mode="min", patience=cfg.train.patience_checks, check_finite=True)
        )
    return callbacks


def _trainer(cfg: DictConfig, paths: RunPaths, callbacks: list[Callback], logger: MLFlowLogger) -> L.Trainer:
    # check_val_every_n_epoch=None: val_check_interval counts steps across epochs.
    # use_distributed_sampler=False: EpochSampler already shards by rank (and resumes).
    return instantiate(
        cfg.trainer,
        max_steps=cfg.train.max_steps,
        max_epochs=cfg.train.get("max_epochs"),
        val_check_interval=cfg.train.val_every_n_steps,
        check_val_every_n_epoch=None,
        callbacks=callbacks,
        logger=logger,
        default_root_dir=paths.output,
        use_distributed_sampler=False,
    )


@contextmanager
def _torch_flags_restored() -> Iterator[None]:
    # Trainer(deterministic=True) switches torch's global flags, _fix_threads the
    # thread count; hand them back.
    saved = (
        torch.are_deterministic_algorithms_enabled(),
        torch.backends.cudnn.benchmark,
        torch.backends.cudnn.deterministic,
        torch.get_num_threads(),
    )
    try:
        yield
    finally:
        torch.use_deterministic_algorithms(saved[0])
        torch.backends.cudnn.benchmark, torch.backends.cudnn.deterministic = saved[1:3]
        torch.set_num_threads(saved[3])


def _start_run(
    cfg: DictConfig, trainer: L.Trainer, logger: MLFlowLogger, paths: RunPaths, fingerprint: str, resumed: bool
) -> None:
    """Records which recipe and MLflow run the checkpoints belong to; logs the config once."""
    if not trainer.is_global_zero:
        return
    write_json(paths.run_state, {"fingerprint": fingerprint, "mlflow_run_id": logger.run_id})
    if not resumed:  # MLflow refuses to change a logged param, and the val interval may change
        logger.log_hyperparams(flatten(cfg))
        logger.experiment.log_text(logger.run_id, OmegaConf.to_yaml(cfg, resolve=True), "config.yaml")


def _relative(path: str) -> str:
    """A path under the working directory as relative (metrics are committed and diffed)."""
    if not path:
        return path
    try:
        return str(Path(path).resolve().relative_to(Path.cwd().resolve()))
    except ValueError:
        return path


def final_metrics(trainer: L.Trainer, label_mean: float) -> dict:
    """The metrics file: the last validation check, the best one, the budget used.

    Read from the curves and checkpoint state (both restored on resume), not from
    callback_metrics or trainer.current_epoch, which a resumed run that has nothing
    left to train lacks or counts differently. `epochs`: the epochs the steps reached
    into, the last one possibly partial.
    """
    best = trainer.checkpoint_callback
    rows = next(c for c in trainer.callbacks if isinstance(c, ValidationCurves)).rows
    last = rows[-1] if rows else {}
    best_score = None if best.best_model_score is None else float(best.best_model_score)
    best_steps = [r["step"] for r in rows if r["val_mae"] == best_score]
    return {
        "train/loss": last.get("train_loss"),
        "val/loss": last.get("val_loss"),
        "val/mae": last.get("val_mae"),
        "val/mse": last.get("val_mse"),
        "best_val_mae": best_score,
        "best_step": best_steps[0] if best_steps else None,
        "validation_checks": len(rows),
        "epochs": last["epoch"] + 1 if rows else 0,
        "global_step": trainer.global_step,
        "train_label_mean": label_mean,
        "best_checkpoint": _relative(best.best_model_path),
    }


def _finish(
    cfg: DictConfig,
    paths: RunPaths,
    trainer: L.Trainer,
    module: CostmapModule,
    datamodule: CostmapDataModule,
    logger: MLFlowLogger,
    label_mean: float,
) -> dict:
    best = trainer.checkpoint_callback
    metrics = final_metrics(trainer, label_mean)
    if not trainer.is_global_zero:
        return metrics
    figure = save_validation_costmaps(
        module, datamodule, best.best_model_path, cfg.train.figure_frames, paths.figure_file
    )
    run, client = logger.run_id, logger.experiment
    for path, folder in (
        (figure, "figures"),
        (paths.output / "curves.csv", "curves"),
        (paths.output / "curves.json", "curves"),
    ):
        if path and Path(path).is_file():
            client.log_artifact(run, str(path), folder)
    _log_dataset_and_model(cfg, run, datamodule, module.network, best.best_model_path)
    with atomic_path(paths.curves_file) as tmp:
        tmp.write_bytes((paths.output / "curves.csv").read_bytes())
    write_json(paths.metrics_file, metrics)
    return metrics


def _dataset_input(cfg: DictConfig, datamodule: CostmapDataModule):
    """The dataset as an MLflow input (the UI's Dataset column): its folder as the source,
    the data fingerprint (which also decides resumption) as the digest, cut to the 36
    characters MLflow's store keeps."""
    import warnings

    from mlflow.data.dataset_source_registry import resolve_dataset_source
    from mlflow.data.meta_dataset import MetaDataset

    folder = Path(cfg.datamodule.dataset_dir)
    with warnings.catch_warnings():  # a local path matches MLflow's local source twice: it warns, then picks it
        warnings.simplefilter("ignore", UserWarning)
        source = resolve_dataset_source(str(folder.absolute()))
    return MetaDataset(source, name=folder.name, digest=datamodule.fingerprint()[:36])


def _log_dataset_and_model(
    cfg: DictConfig, run_id: str, datamodule: CostmapDataModule, network: CostmapNet, best_checkpoint: str
) -> None:
    """In the Lightning logger's run, reopened once: the dataset as its training input, and
    best.ckpt's weights (no optimiser state) as its MLflow model, registered as
    `marstrav-costmap` with the alias of the variant (`models.mlflow_model`)."""
    import mlflow

    from marstrav.models.mlflow_model import log_costmap_model

    mlflow.set_tracking_uri(tracking_uri(cfg))
    with mlflow.start_run(run_id=run_id):
        mlflow.log_input(_dataset_input(cfg, datamodule), context="training")
        if not best_checkpoint:
            return
        sweep_job = _multirun_job_dir() is not None  # a sweep job leaves @<variant> to the pipeline's model
        version = log_costmap_model(
            network, variant_model_config(cfg), read_checkpoint(best_checkpoint), cfg.variant, set_alias=not sweep_job
        )
    log.info("registered %s version %s%s", version.name, version.version, "" if sweep_job else f" as @{cfg.variant}")
