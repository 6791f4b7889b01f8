"""The LightningModule of the costmap network (paper, "Training and Optimization").

`CostmapModule` holds the training logic only; the network, loss and optimizer come
from config. Validation MAE/MSE are pooled over the labelled cells of the whole split
(sum |e| / n_cells), as the paper's metric, not averaged over batches.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import lightning as L
import torch
import torchmetrics
from torch.optim.lr_scheduler import LambdaLR

from marstrav.data.datamodule import CostmapBatch
from marstrav.models.checkpoint import restore_frozen_encoder, strip_frozen_encoder
from marstrav.models.costmap_net import CostmapNet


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


def warmup_cosine(
    optimizer: torch.optim.Optimizer, total_steps: int, warmup_steps: int = 0, final_lr_ratio: float = 0.0
) -> LambdaLR:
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

    def __init__(
        self,
        network: CostmapNet,
        loss: torch.nn.Module,
        optimizer: Callable[..., torch.optim.Optimizer],
        lr_schedule: Callable[..., torch.optim.lr_scheduler.LRScheduler] | None = None,
    ) -> None:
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
