"""Training callbacks: EMA weight averaging, the validation curves, validating the last step,
last.ckpt between validation checks."""

from __future__ import annotations

import math
from pathlib import Path

from lightning.pytorch.callbacks import Callback, ModelCheckpoint, WeightAveraging
from torch.optim.swa_utils import get_ema_multi_avg_fn

from marstrav.io.files import atomic_path, write_json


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

        self.rows.append(
            {
                "step": trainer.global_step,
                "epoch": trainer.current_epoch,
                "train_loss": math.fsum(self._losses) / len(self._losses) if self._losses else None,
                "val_loss": value("val/loss"),
                "val_mae": value("val/mae"),
                "val_mse": value("val/mse"),
                "lr": trainer.optimizers[0].param_groups[0]["lr"] if trainer.optimizers else None,
            }
        )
        self._losses = []
        if trainer.is_global_zero:
            self._write()

    def _write(self) -> None:
        write_json(self.folder / "curves.json", self.rows)
        with atomic_path(self.folder / "curves.csv") as tmp:
            lines = [",".join(self.rows[0])] + [
                ",".join("" if v is None else str(v) for v in r.values()) for r in self.rows
            ]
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
        if 0 < trainer.max_steps <= trainer.global_step or (
            last_epoch and trainer.fit_loop.epoch_loop.batch_progress.is_last_batch
        ):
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
