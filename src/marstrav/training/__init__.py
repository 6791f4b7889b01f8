"""Training the costmap network: `module` (the LightningModule, its metric and lr
schedule), `callbacks`, `figure`, and `stage` (the train stage: run paths and state, resuming, MLflow logging).

`warmup_cosine` is named here as well because configs (`train.lr_schedule._target_`,
recorded in every run's fingerprint and MLflow params) spell it
`marstrav.training.warmup_cosine`.
"""

from marstrav.training.module import warmup_cosine

__all__ = ["warmup_cosine"]
