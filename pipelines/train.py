"""DVC stage `train@<variant>`: dataset -> costmap network checkpoints, one MLflow run
(`train@<variant>`) whose model, best.ckpt's weights, is registered as
`models:/marstrav-costmap@<variant>`.

    python pipelines/train.py variant=no_color                 # one variant
    python pipelines/train.py -m variant=full,no_color         # a Hydra sweep
    python pipelines/train.py trainer=ddp                      # every GPU of the node

Resumes from <train.models_dir>/<variant>/checkpoints/last.ckpt when it was made by the
same config and dataset. The metrics go to <train.metrics_dir>/train_<variant>.json; the
MLflow run id and the stage's duration to checkpoints/run.json.
"""

import logging
import time

from lightning.pytorch.utilities import rank_zero_only
from omegaconf import DictConfig

from marstrav.config import stage_main
from marstrav.io.files import write_json
from marstrav.training.stage import RUN_STATE, read_run_state, run_paths, train

log = logging.getLogger("marstrav")


@stage_main
def main(cfg: DictConfig) -> None:
    started = time.perf_counter()
    metrics = train(cfg)
    if rank_zero_only.rank != 0:
        return
    # The stage's duration is run-specific: in run.json (beside the MLflow run id), so the
    # metrics file repeats exactly.
    duration_s = round(time.perf_counter() - started, 2)
    write_json(run_paths(cfg).checkpoints / RUN_STATE, {**read_run_state(cfg), "duration_s": duration_s})
    log.info("train %s: best val/mae %s at step %s of %s", cfg.variant, metrics["best_val_mae"], metrics["best_step"],
             metrics["global_step"])


if __name__ == "__main__":
    main()
