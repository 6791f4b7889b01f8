"""Training the costmap network (paper, "Training and Optimization"): Lightning + MLflow.

`CostmapModule` holds the training logic only; the network, loss and optimizer come
from config. `train(cfg)` is the stage: a short list of named steps, below.
Validation MAE/MSE are pooled over the labelled cells of the whole split
(sum |e| / n_cells), as the paper's metric, not averaged over batches.

The budget is a number of optimiser steps (`train.max_steps`), never wall-clock time,
and validation runs every `train.val_every_n_steps` steps: a run's metrics depend on
its config and seed only. On the CPU it is bit-for-bit repeatable (fixed thread
count, deterministic algorithms); run-specific facts (MLflow run id, duration) live
in run.json beside the checkpoints, not in the metrics file.
"""

from __future__ import annotations

import hashlib
import json
import logging
import math
import shutil
import zipfile
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import NamedTuple

import lightning as L
import torch
import torchmetrics
from hydra.utils import instantiate
from lightning.pytorch.callbacks import Callback, EarlyStopping, LearningRateMonitor, ModelCheckpoint, WeightAveraging
from lightning.pytorch.loggers import MLFlowLogger
from lightning.pytorch.utilities import rank_zero_only
from omegaconf import DictConfig, OmegaConf
from torch.optim.lr_scheduler import LambdaLR
from torch.optim.swa_utils import get_ema_multi_avg_fn

from marstrav.data.datamodule import CostmapBatch, CostmapDataModule, collate_frames
from marstrav.data.shards import read_index
from marstrav.errors import InputError, unreadable_file_cause
from marstrav.io.files import atomic_path, write_json
from marstrav.models.costmap_net import CostmapNet
from marstrav.models.variants import variant_config
from marstrav.models.weights import is_weights_file, read_weights
from marstrav.tracking import artifact_location, flatten, run_tags, stage_run_name, tracking_uri

log = logging.getLogger(__name__)

_FROZEN_PREFIX = "network.image_encoder."
RUN_STATE = "run.json"  # beside the checkpoints: what they were trained from, and the MLflow run


class PooledCellError(torchmetrics.Metric):
    """MAE and MSE pooled over labelled cells of every batch seen (summed across ranks)."""

    full_state_update = False

    def __init__(self) -> None:
        super().__init__()
        self.add_state("abs_sum", torch.tensor(0.0, dtype=torch.float64), dist_reduce_fx="sum")
        self.add_state("sq_sum", torch.tensor(0.0, dtype=torch.float64), dist_reduce_fx="sum")
        self.add_state("n_cells", torch.tensor(0, dtype=torch.long), dist_reduce_fx="sum")

    def update(self, predicted: torch.Tensor, label: torch.Tensor, mask: torch.Tensor) -> None:
        error = (predicted.detach() - label)[mask].double()
        self.abs_sum += error.abs().sum()
        self.sq_sum += error.square().sum()
        self.n_cells += error.numel()

    def compute(self) -> tuple[torch.Tensor, torch.Tensor]:
        n = self.n_cells.double()  # 0 cells: NaN, which EarlyStopping reports as not finite
        return (self.abs_sum / n).float(), (self.sq_sum / n).float()


class WarmupCosine:
    """lr factor after `step` optimiser steps: linear warm-up, then cosine decay.

    Steps 0 .. warmup_steps - 1 ramp (step + 1) / warmup_steps up to 1 (step 0 already
    moves the weights); from warmup_steps the factor falls along half a cosine to
    `final_lr_ratio` at `total_steps`, and stays there. A plain object, not a
    lambda, so LambdaLR keeps it in its (checkpointed) state.
    """

    def __init__(self, total_steps: int, warmup_steps: int = 0, final_lr_ratio: float = 0.0) -> None:
        if total_steps < 1 or not 0 <= warmup_steps <= total_steps:
            raise ValueError(f"lr schedule needs 0 <= warmup_steps ({warmup_steps}) <= total_steps ({total_steps})")
        if not 0.0 <= final_lr_ratio <= 1.0:
            raise ValueError(f"final_lr_ratio must be in [0, 1], got {final_lr_ratio}")
        self.total_steps, self.warmup_steps, self.final_lr_ratio = total_steps, warmup_steps, final_lr_ratio

    def __call__(self, step: int) -> float:
        if step < self.warmup_steps:
            return (step + 1) / self.warmup_steps
        decay_steps = self.total_steps - self.warmup_steps
        progress = 1.0 if decay_steps == 0 else min((step - self.warmup_steps) / decay_steps, 1.0)
        return self.final_lr_ratio + (1.0 - self.final_lr_ratio) * 0.5 * (1.0 + math.cos(math.pi * progress))


def warmup_cosine(optimizer: torch.optim.Optimizer, total_steps: int, warmup_steps: int = 0,
                  final_lr_ratio: float = 0.0) -> LambdaLR:
    """The config's lr schedule (``_partial_``): peak lr = the optimizer's lr."""
    return LambdaLR(optimizer, WarmupCosine(total_steps, warmup_steps, final_lr_ratio))


class CostmapModule(L.LightningModule):
    """Trains an injected CostmapNet with an injected loss, optimizer and lr schedule.

    `optimizer` is a partial (``_partial_: true``) called with the trainable
    parameters; `lr_schedule` (optional) a partial called with the optimizer and
    ``total_steps`` (the trainer's max_steps), stepped after every optimiser step.
    The frozen image encoder is left out of checkpoints (it is rebuilt from config);
    its cache key is stored instead and checked on load.
    """

    def __init__(self, network: CostmapNet, loss: torch.nn.Module,
                 optimizer: Callable[..., torch.optim.Optimizer],
                 lr_schedule: Callable[..., torch.optim.lr_scheduler.LRScheduler] | None = None) -> None:
        super().__init__()
        self.network = network
        self.loss = loss
        self.optimizer_factory = optimizer
        self.schedule_factory = lr_schedule
        self.val_error = PooledCellError()
        self.val_loss = torchmetrics.MeanMetric()  # weighted by frames, summed across ranks
        self._encoder_key: str | None = None

    def forward(self, batch: CostmapBatch) -> torch.Tensor:
        if self.network.image_encoder is None:
            return self.network(batch.points, batch.point_valid)
        return self.network(batch.points, batch.point_valid, image_embedding=self.image_embedding(batch))

    def image_embedding(self, batch: CostmapBatch) -> torch.Tensor:
        """Cached embeddings where the image is clean, the encoder's where it was augmented."""
        if batch.image_embedding is None:
            return self.network.encode_image(batch.image)
        embedding = batch.image_embedding.clone()
        fresh = ~batch.embedding_valid
        if fresh.any():
            embedding[fresh] = self.network.encode_image(batch.image[fresh]).to(embedding.dtype)
        return embedding

    def training_step(self, batch: CostmapBatch, batch_idx: int) -> torch.Tensor:
        terms = self.loss(self(batch), batch.label, batch.mask)
        size = len(batch)
        self.log("train/loss", terms.total, on_step=True, prog_bar=True, batch_size=size)
        self.log("train/huber", terms.huber, on_step=True, batch_size=size)
        self.log("train/smoothness", terms.smoothness, on_step=True, batch_size=size)
        return terms.total

    def validation_step(self, batch: CostmapBatch, batch_idx: int) -> None:
        predicted = self(batch)
        self.val_error.update(predicted, batch.label, batch.mask)
        self.val_loss.update(self.loss(predicted, batch.label, batch.mask).total.detach(), weight=len(batch))

    def on_validation_epoch_end(self) -> None:
        mae, mse = self.val_error.compute()  # already summed over ranks
        values = {"val/mae": mae, "val/mse": mse, "val/loss": self.val_loss.compute()}
        for key, value in values.items():  # for the callbacks (best.ckpt, early stopping, curves)
            self.log(key, value, prog_bar=key == "val/mae", logger=False)
        if self.logger is not None and not self.trainer.sanity_checking:
            # MLflow at the global step (Lightning's own logging step lags it by one here)
            self.logger.log_metrics({key: float(value) for key, value in values.items()}, step=self.global_step)
        self.val_error.reset()
        self.val_loss.reset()

    def configure_optimizers(self):
        optimizer = self.optimizer_factory(params=[p for p in self.parameters() if p.requires_grad])
        if self.schedule_factory is None:
            return optimizer
        if self.trainer.max_steps < 1:
            raise ValueError("an lr schedule needs the step budget: set train.max_steps")
        scheduler = self.schedule_factory(optimizer, total_steps=self.trainer.max_steps)
        return {"optimizer": optimizer, "lr_scheduler": {"scheduler": scheduler, "interval": "step", "frequency": 1}}

    def encoder_key(self) -> str | None:
        if self.network.image_encoder is None:
            return None
        if self._encoder_key is None:  # hashing the weights takes a moment: once
            self._encoder_key = self.network.image_encoder.cache_key()
        return self._encoder_key

    def on_save_checkpoint(self, checkpoint: dict) -> None:
        strip_frozen_encoder(checkpoint, self.encoder_key())

    def on_load_checkpoint(self, checkpoint: dict) -> None:
        restore_frozen_encoder(checkpoint, self.network, self.encoder_key())


# The weights a checkpoint holds: "state_dict", and with weight averaging the trained
# (not averaged) weights too, which a resumed run continues from.
_WEIGHT_KEYS = ("state_dict", "current_model_state")


def strip_frozen_encoder(checkpoint: dict, encoder_key: str | None) -> None:
    if encoder_key is None:
        return
    for state in (checkpoint[k] for k in _WEIGHT_KEYS if k in checkpoint):
        for key in [k for k in state if k.startswith(_FROZEN_PREFIX)]:
            del state[key]
    checkpoint["image_encoder_cache_key"] = encoder_key


def restore_frozen_encoder(checkpoint: dict, network: CostmapNet, encoder_key: str | None) -> None:
    saved_key = checkpoint.get("image_encoder_cache_key")
    if saved_key is None:
        return
    if saved_key != encoder_key:
        raise ValueError("checkpoint was trained with another image encoder (weights or preprocessing "
                         f"differ: cache key {saved_key[:12]} vs {str(encoder_key)[:12]})")
    encoder_state = {_FROZEN_PREFIX + k: v for k, v in network.image_encoder.state_dict().items()}
    for key in _WEIGHT_KEYS:
        if key in checkpoint:
            checkpoint[key].update(encoder_state)


def read_checkpoint(checkpoint_path: str | Path) -> dict:
    """A training checkpoint (or a `models.weights` file) as a dict; one line if unreadable."""
    path = Path(checkpoint_path)
    if not path.is_file():
        raise InputError(path, "checkpoint does not exist")
    if is_weights_file(path):
        return read_weights(path)
    try:
        return torch.load(path, map_location="cpu", weights_only=True)
    except Exception as error:  # truncated, foreign or not tensors: one line, no torch advice
        raise InputError(path, f"cannot read the checkpoint: {unreadable_file_cause(error)}; "
                         "retrain it (dvc repro train@<variant>)") from None


def load_network_weights(network: CostmapNet, checkpoint_path: str | Path) -> CostmapNet:
    """Loads a training checkpoint's weights (or a weights-only `.safetensors` file of
    `models.weights`) into a network built from the same config."""
    checkpoint = read_checkpoint(checkpoint_path)
    key = None if network.image_encoder is None else network.image_encoder.cache_key()
    restore_frozen_encoder(checkpoint, network, key)
    prefix = "network."
    network.load_state_dict({k[len(prefix):]: v for k, v in checkpoint["state_dict"].items()
                             if k.startswith(prefix)}, strict=True)
    return network


class EMAWeights(WeightAveraging):
    """An exponential moving average of the weights, updated after every optimiser step
    from `start_step` on: w_ema <- decay * w_ema + (1 - decay) * w (the first update
    copies w). Validation, best.ckpt's "state_dict" and so evaluation use the average;
    the trained weights travel in the checkpoint too, so a resumed run goes on exactly.
    BatchNorm statistics are averaged with the weights. Before the first update,
    validation sees the trained weights (Lightning's callback would swap in its copy of
    the initial ones).
    """

    def __init__(self, decay: float, start_step: int = 0) -> None:
        if not 0.0 < decay < 1.0:
            raise ValueError(f"train.weight_averaging.decay must be in (0, 1), got {decay}")
        if start_step < 0:
            raise ValueError(f"train.weight_averaging.start_step must be >= 0, got {start_step}")
        super().__init__(use_buffers=True, multi_avg_fn=get_ema_multi_avg_fn(decay))
        self.decay, self.start_step = decay, start_step
        self._swapped = False

    def should_update(self, step_idx: int | None = None, epoch_idx: int | None = None) -> bool:
        return step_idx is not None and step_idx + 1 >= max(self.start_step, 1)

    def _has_average(self) -> bool:
        return self._average_model is not None and int(self._average_model.n_averaged) > 0

    def on_validation_epoch_start(self, trainer, pl_module) -> None:
        self._swapped = self._has_average()
        if self._swapped:
            self._swap_models(pl_module)

    def on_validation_epoch_end(self, trainer, pl_module) -> None:
        if self._swapped:
            self._swap_models(pl_module)
            self._swapped = False

    def on_train_end(self, trainer, pl_module) -> None:
        if self._has_average():
            self._copy_average_to_current(pl_module)


def weight_averaging(settings) -> list[Callback]:
    """train.weight_averaging: null (none) or {decay, start_step}."""
    if settings is None:
        return []
    return [EMAWeights(float(settings.decay), int(settings.get("start_step", 0)))]


class ValidationCurves(Callback):
    """One row per validation check in curves.csv / curves.json (written by rank 0).

    A row: global step, epoch, mean train loss over the steps since the previous
    check, validation loss / MAE / MSE, and the lr of the next step. No wall-clock
    fields, so the files repeat exactly. The rows travel in checkpoints, so a resumed
    run continues the same table, and the final metrics are read from it.
    """

    def __init__(self, folder: str | Path) -> None:
        self.folder = Path(folder)
        self.rows: list[dict] = []
        self._losses: list[float] = []

    def on_train_batch_end(self, trainer, pl_module, outputs, batch, batch_idx) -> None:
        self._losses.append(float(outputs["loss"]))

    def on_validation_end(self, trainer, pl_module) -> None:
        if trainer.sanity_checking:
            return
        metrics = trainer.callback_metrics

        def value(key):
            return float(metrics[key]) if key in metrics else None

        self.rows.append({"step": trainer.global_step, "epoch": trainer.current_epoch,
                          "train_loss": math.fsum(self._losses) / len(self._losses) if self._losses else None,
                          "val_loss": value("val/loss"), "val_mae": value("val/mae"), "val_mse": value("val/mse"),
                          "lr": trainer.optimizers[0].param_groups[0]["lr"] if trainer.optimizers else None})
        self._losses = []
        if trainer.is_global_zero:
            self._write()

    def _write(self) -> None:
        write_json(self.folder / "curves.json", self.rows)
        with atomic_path(self.folder / "curves.csv") as tmp:
            lines = [",".join(self.rows[0])] + [",".join("" if v is None else str(v) for v in r.values())
                                                for r in self.rows]
            tmp.write_text("\n".join(lines) + "\n")

    def state_dict(self) -> dict:
        return {"rows": self.rows, "losses": self._losses}

    def load_state_dict(self, state: dict) -> None:
        self.rows, self._losses = list(state["rows"]), list(state["losses"])


class ValidateLastStep(Callback):
    """Validates the final step even when the budget is no multiple of the interval.

    Lightning validates on a step where `should_stop` is set; setting it on the last
    step (max_steps, or the last batch of max_epochs) ends fit there anyway.
    """

    def on_train_batch_end(self, trainer, pl_module, outputs, batch, batch_idx) -> None:
        last_epoch = trainer.max_epochs not in (None, -1) and trainer.current_epoch + 1 >= trainer.max_epochs
        if (0 < trainer.max_steps <= trainer.global_step
                or (last_epoch and trainer.fit_loop.epoch_loop.batch_progress.is_last_batch)):
            trainer.should_stop = True


class StepCheckpoint(ModelCheckpoint):
    """last.ckpt every n steps, except on steps that get validated.

    Those are saved after their check instead (by the validation-end writer): a
    checkpoint from before the check would make a resumed run skip it.
    """

    def __init__(self, val_every_n_steps: int, **kwargs) -> None:
        super().__init__(**kwargs)
        self.val_every_n_steps = val_every_n_steps

    def on_train_batch_end(self, trainer, pl_module, outputs, batch, batch_idx) -> None:
        if trainer.global_step % self.val_every_n_steps == 0 or trainer.should_stop:
            return
        super().on_train_batch_end(trainer, pl_module, outputs, batch, batch_idx)


# ---------------------------------------------------------------------------- the stage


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
        module = CostmapModule(network, instantiate(cfg.loss), instantiate(cfg.train.optimizer),
                               instantiate(cfg.train.get("lr_schedule")))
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


def run_paths(cfg: DictConfig, variant: str | None = None) -> RunPaths:
    """The files of `variant` (default: cfg.variant), e.g. for evaluation to find best.ckpt."""
    variant = variant or cfg.variant
    output = Path(cfg.train.models_dir) / variant
    metrics_dir = Path(cfg.train.metrics_dir)
    return RunPaths(output, output / "checkpoints", metrics_dir / f"train_{variant}.json",
                    Path(cfg.train.figures_dir) / f"train_costmaps_{variant}.png", metrics_dir / f"curves_{variant}.csv")


def read_run_state(cfg: DictConfig, variant: str | None = None) -> dict:
    """`variant`'s run.json beside its checkpoints ({} if there is none): `fingerprint`,
    `mlflow_run_id` and, once the stage has finished, its `duration_s`.

    Bad JSON, or a field of the wrong type, is an InputError naming the file.
    """
    path = run_paths(cfg, variant).checkpoints / RUN_STATE
    if not path.is_file():
        return {}
    try:
        state = json.loads(path.read_text())
    except (UnicodeDecodeError, json.JSONDecodeError) as err:
        raise InputError(path, f"not valid JSON ({err}); re-run the train stage") from None
    if not isinstance(state, dict):
        raise InputError(path, f"expected a JSON object, got {type(state).__name__}; re-run the train stage")
    for key, types in (("fingerprint", str), ("mlflow_run_id", str), ("duration_s", (int, float))):
        value = state.get(key)
        if value is not None and (not isinstance(value, types) or isinstance(value, bool)):
            raise InputError(path, f"{key} is {value!r}, not a {'number' if key == 'duration_s' else 'string'}; "
                                   "re-run the train stage")
    return state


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
        raise InputError("config", f"train.lr_schedule.warmup_steps must lie in 0 .. train.max_steps "
                                   f"({cfg.train.max_steps}), got {warmup!r}")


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
        log.warning("!!! variant %s trains with a RANDOM-INIT image encoder (image_encoder=random): "
                    "its image features carry no pretrained semantics; the MLflow run is tagged "
                    "image_encoder_pretrained=false !!!", cfg.variant)
    return network


def _datamodule(cfg: DictConfig, network: CostmapNet) -> CostmapDataModule:
    encoder = network.image_encoder if cfg.datamodule.get("embedding_cache_dir") else None
    return instantiate(cfg.datamodule, image_encoder=encoder)


def _run_fingerprint(cfg: DictConfig, datamodule: CostmapDataModule) -> str:
    """What a checkpoint depends on: all of cfg.train but when to validate or stop early and
    where files go. max_steps is recipe: the lr schedule decays over it."""
    not_recipe = {"max_epochs", "val_every_n_steps", "patience_checks", "figure_frames",
                  "models_dir", "metrics_dir", "figures_dir"}

    def plain(node):  # resolved inside cfg, where its interpolations point
        return OmegaConf.to_container(node, resolve=True) if isinstance(node, DictConfig) else node

    recipe = {"data": datamodule.fingerprint(), "model": plain(variant_model_config(cfg)), "loss": plain(cfg.loss),
              "train": {k: plain(v) for k, v in cfg.train.items() if k not in not_recipe},
              "batch_size": cfg.datamodule.batch_size, "augment": plain(cfg.datamodule.augment)}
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
    last = checkpoint_dir / "last.ckpt"
    state_file = checkpoint_dir / RUN_STATE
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


def _logger(cfg: DictConfig, network: CostmapNet, datamodule: CostmapDataModule,
            run_id: str | None) -> MLFlowLogger:
    pretrained = network.image_encoder_pretrained
    tags = {**run_tags(cfg, "train"), "variant": cfg.variant, "input_data_hash": datamodule.fingerprint(),
            "image_encoder_pretrained": "none" if pretrained is None else str(pretrained).lower()}
    if network.image_encoder is not None:
        tags["image_encoder"] = network.image_encoder.name
        tags["image_encoder_sha256"] = network.image_encoder.weights_sha256 or "none"
    return MLFlowLogger(experiment_name=cfg.tracking.experiment, run_name=stage_run_name(cfg, "train", cfg.variant),
                        tracking_uri=tracking_uri(cfg), tags=tags, artifact_location=artifact_location(cfg),
                        run_id=run_id, log_model=False)


def _callbacks(cfg: DictConfig, paths: RunPaths) -> list[Callback]:
    # best.ckpt is the first ModelCheckpoint: trainer.checkpoint_callback. last.ckpt
    # comes from two unmonitored writers (after every validation check, and every n
    # steps in between), not from save_last, which Lightning 2.6 skips on checks that
    # set no new best. No version counter: both must overwrite the one file.
    best = ModelCheckpoint(dirpath=paths.checkpoints, filename="best", monitor="val/mae", mode="min",
                           save_top_k=1, auto_insert_metric_name=False, enable_version_counter=False)
    after_check = ModelCheckpoint(dirpath=paths.checkpoints, filename="last", save_top_k=1,
                                  enable_version_counter=False, every_n_epochs=1)  # on validation end
    between = StepCheckpoint(cfg.train.val_every_n_steps, dirpath=paths.checkpoints, filename="last", save_top_k=1,
                             enable_version_counter=False, every_n_train_steps=cfg.train.checkpoint_every_n_steps)
    callbacks = [*weight_averaging(cfg.train.get("weight_averaging")), best, after_check, between,
                 ValidateLastStep(), ValidationCurves(paths.output), LearningRateMonitor(logging_interval="step")]
    if cfg.train.get("patience_checks") is not None:  # counts validation checks, not epochs
        callbacks.append(EarlyStopping(monitor="val/mae", mode="min", patience=cfg.train.patience_checks,
                                       check_finite=True))
    return callbacks


def _trainer(cfg: DictConfig, paths: RunPaths, callbacks: list[Callback], logger: MLFlowLogger) -> L.Trainer:
    # check_val_every_n_epoch=None: val_check_interval counts steps across epochs.
    # use_distributed_sampler=False: EpochSampler already shards by rank (and resumes).
    return instantiate(cfg.trainer, max_steps=cfg.train.max_steps, max_epochs=cfg.train.get("max_epochs"),
                       val_check_interval=cfg.train.val_every_n_steps, check_val_every_n_epoch=None,
                       callbacks=callbacks, logger=logger, default_root_dir=paths.output,
                       use_distributed_sampler=False)


@contextmanager
def _torch_flags_restored() -> Iterator[None]:
    # Trainer(deterministic=True) switches torch's global flags, _fix_threads the
    # thread count; hand them back.
    saved = (torch.are_deterministic_algorithms_enabled(), torch.backends.cudnn.benchmark,
             torch.backends.cudnn.deterministic, torch.get_num_threads())
    try:
        yield
    finally:
        torch.use_deterministic_algorithms(saved[0])
        torch.backends.cudnn.benchmark, torch.backends.cudnn.deterministic = saved[1:3]
        torch.set_num_threads(saved[3])


def _start_run(cfg: DictConfig, trainer: L.Trainer, logger: MLFlowLogger, paths: RunPaths,
               fingerprint: str, resumed: bool) -> None:
    """Records which recipe and MLflow run the checkpoints belong to; logs the config once."""
    if not trainer.is_global_zero:
        return
    write_json(paths.checkpoints / RUN_STATE, {"fingerprint": fingerprint, "mlflow_run_id": logger.run_id})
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
    return {"train/loss": last.get("train_loss"), "val/loss": last.get("val_loss"), "val/mae": last.get("val_mae"),
            "val/mse": last.get("val_mse"), "best_val_mae": best_score,
            "best_step": best_steps[0] if best_steps else None, "validation_checks": len(rows),
            "epochs": last["epoch"] + 1 if rows else 0, "global_step": trainer.global_step,
            "train_label_mean": label_mean, "best_checkpoint": _relative(best.best_model_path)}


def _finish(cfg: DictConfig, paths: RunPaths, trainer: L.Trainer, module: CostmapModule,
            datamodule: CostmapDataModule, logger: MLFlowLogger, label_mean: float) -> dict:
    best = trainer.checkpoint_callback
    metrics = final_metrics(trainer, label_mean)
    if not trainer.is_global_zero:
        return metrics
    figure = _costmap_figure(cfg, paths, module, datamodule, best.best_model_path)
    run, client = logger.run_id, logger.experiment
    for path, folder in ((figure, "figures"), (paths.output / "curves.csv", "curves"),
                         (paths.output / "curves.json", "curves")):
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


def _log_dataset_and_model(cfg: DictConfig, run_id: str, datamodule: CostmapDataModule, network: CostmapNet,
                           best_checkpoint: str) -> None:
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
        version = log_costmap_model(network, variant_model_config(cfg), read_checkpoint(best_checkpoint), cfg.variant)
    log.info("registered %s version %s as @%s", version.name, version.version, cfg.variant)


@torch.no_grad()
def _costmap_figure(cfg: DictConfig, paths: RunPaths, module: CostmapModule, datamodule: CostmapDataModule,
                    best_checkpoint: str) -> Path:
    from marstrav.reporting.costmap_figure import save_costmap_figure

    network = module.network.cpu()
    if best_checkpoint:
        load_network_weights(network, best_checkpoint)
    network.eval()
    samples = datamodule.splits["val"]
    n = min(cfg.train.figure_frames, len(samples))
    batch = collate_frames([samples[i] for i in range(n)])
    predicted = module(batch)
    grid = samples.frames.grid
    titles = [samples.frames.frames[i]["frame_id"] for i in range(n)]
    return save_costmap_figure(predicted.numpy(), batch.label.numpy(), batch.mask.numpy(), titles,
                               (grid.x_min_m, grid.x_max_m, grid.y_min_m, grid.y_max_m), paths.figure_file)
