"""DVC stage `train@<variant>`: dataset -> costmap network checkpoints, one MLflow run
(`train@<variant>`) whose model, best.ckpt's weights, is registered as
`models:/marstrav-costmap@<variant>`.

    python pipelines/train.py variant=no_color                 # one variant
    python pipelines/train.py -m variant=full,no_color         # a Hydra sweep
    python pipelines/train.py trainer=ddp                      # every GPU of the node

Resumes from data/models/<variant>/checkpoints/last.ckpt when it was made by the
same config and dataset (`marstrav.layout`; a `-m` sweep job writes under its own
multirun/<date>/<job>/ folder instead). The metrics go to reports/metrics/train_<variant>.json; the
MLflow run id and the stage's duration to checkpoints/run.json.
"""

import logging
import time

from lightning.pytorch.utilities import rank_zero_only
from omegaconf import DictConfig

from marstrav.config import stage_main
from marstrav.io.files import write_json
from marstrav.training.run_state import read_run_state
from marstrav.training.stage import run_paths, train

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
    state = run_paths(cfg).run_state
    write_json(state, {**read_run_state(state), "duration_s": duration_s})
    log.info(
        "train %s: best val/mae %s at step %s of %s",
        cfg.variant,
        metrics["best_val_mae"],
        metrics["best_step"],
        metrics["global_step"],
    )


if __name__ == "__main__":
    main()
