"""DVC stage `train@<variant>`: dataset -> costmap network checkpoints, one MLflow run.

    python pipelines/train.py variant=no_color                 # one variant
    python pipelines/train.py -m variant=full,no_color         # a Hydra sweep
    python pipelines/train.py trainer=ddp                      # every GPU of the node

Resumes from <train.output_dir>/checkpoints/last.ckpt when it was made by the same
config and dataset.
"""

import json
import logging
import time

from omegaconf import DictConfig

from marstrav.config import stage_main
from marstrav.io.files import write_json
from marstrav.training import run_paths, train

log = logging.getLogger("marstrav")


@stage_main
def main(cfg: DictConfig) -> None:
    started = time.perf_counter()
    metrics = train(cfg)
    metrics_file = run_paths(cfg).metrics_file  # the stage's own duration, beside its metrics
    write_json(metrics_file, {**json.loads(metrics_file.read_text()),
                              "duration_s": round(time.perf_counter() - started, 2)})
    log.info("train %s: best val/mae %s after %s epochs", cfg.variant, metrics["best_val_mae"], metrics["epochs"])


if __name__ == "__main__":
    main()
