"""One config-loading path for every stage script, DVC or Hydra sweep alike.

`conf/` is the single source of truth; `params.yaml` is its committed composition,
written by DVC's own Hydra composition (`dvc exp run -S ...`) or by
`python -m marstrav.config compose` (same function, so the bytes agree).
Under DVC a stage runs as ``python pipelines/X.py -cd . -cn params hydra.run.dir=.
hydra.output_subdir=null``; outside DVC the same script sweeps from `conf/`.
"""

from __future__ import annotations

import argparse
import functools
import logging
import signal
import sys
import threading
from pathlib import Path
from typing import Callable

from omegaconf import DictConfig

from marstrav.errors import InputError

REPO_ROOT = Path(__file__).resolve().parents[2]
# The package's conf/: a link to the checkout's conf/ in a checkout, a copy in an install.
CONF_DIR = Path(__file__).resolve().parent / "conf"
CONFIG_NAME = "config"

log = logging.getLogger("marstrav")


class Interrupted(KeyboardInterrupt):
    """SIGTERM delivered to a stage, raised where the stage is, as Ctrl-C is.

    Python's default SIGTERM ends the process on the spot: joblib's worker processes
    live on, orphaned, writing bags nobody records, and the MLflow run stays RUNNING.
    Unwinding instead lets every ``with`` block close (joblib stops its workers,
    `tracking.stage_run` ends the run KILLED).
    """

    def __init__(self, signum: int):
        self.signum = signum
        super().__init__(signal.Signals(signum).name)


def _raise_interrupted(signum, _frame) -> None:
    raise Interrupted(signum)


@functools.lru_cache(maxsize=1)
def _once_per_process() -> None:
    # Set once, in the main thread: later stages in the same process keep it.
    signal.signal(signal.SIGTERM, _raise_interrupted)


def stage_main(task: Callable[[DictConfig], object]) -> Callable[[], None]:
    """Decorate a stage's ``main(cfg)``: Hydra app over `conf/`, bad input as one line.

    An :class:`InputError` ends the process with exit code 2 and one line on stderr
    naming the file and the cause, instead of a traceback. SIGTERM and Ctrl-C unwind
    the stage (`Interrupted`) and end it with one line and exit code 128 + the signal.
    """
    import hydra

    @functools.wraps(task)
    def guarded(cfg: DictConfig) -> object:
        if threading.current_thread() is threading.main_thread():
            _once_per_process()
        try:
            return task(cfg)
        except KeyboardInterrupt as err:
            signum = err.signum if isinstance(err, Interrupted) else signal.SIGINT
            print(f"error: stopped by {signal.Signals(signum).name}; run the stage again to resume",
                  file=sys.stderr)
            sys.exit(128 + int(signum))
        except Exception as err:  # noqa: BLE001 - only InputError (maybe wrapped) is ours
            cause = err if isinstance(err, InputError) else err.__cause__
            if not isinstance(cause, InputError):  # e.g. raised inside hydra's instantiate
                raise
            print(f"error: {cause}", file=sys.stderr)
            sys.exit(2)

    return hydra.main(version_base="1.3", config_path=str(CONF_DIR), config_name=CONFIG_NAME)(guarded)


def compose(overrides: list[str] | None = None, config_name: str = CONFIG_NAME) -> DictConfig:
    """Compose `conf/` in-process (tests, notebooks), interpolations resolved."""
    from hydra import compose as hydra_compose
    from hydra import initialize_config_dir
    from omegaconf import OmegaConf

    with initialize_config_dir(str(CONF_DIR), version_base="1.3"):
        cfg = hydra_compose(config_name=config_name, overrides=list(overrides or []))
    OmegaConf.resolve(cfg)
    return cfg


def compose_params(out: Path, overrides: list[str] | None = None) -> None:
    """Write the composition of `conf/` to `out` as `dvc exp run -S` does, byte for byte.

    DVC (3.x, `dvc.utils.hydra.compose_and_dump`) composes with Hydra's compose API
    (version_base None), resolves the interpolations and writes ``OmegaConf.to_yaml``;
    so does this, with Hydra's public API only. `tests/test_config.py` checks that the
    committed params.yaml is this composition.
    """
    from hydra import compose as hydra_compose
    from hydra import initialize_config_dir
    from omegaconf import OmegaConf

    from marstrav.io.files import atomic_path

    with initialize_config_dir(str(CONF_DIR), version_base=None):
        cfg = hydra_compose(config_name=CONFIG_NAME, overrides=list(overrides or []))
    OmegaConf.resolve(cfg)
    with atomic_path(out) as tmp:
        tmp.write_text(OmegaConf.to_yaml(cfg), encoding="utf-8")


def _main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(prog="python -m marstrav.config")
    sub = parser.add_subparsers(dest="command", required=True)
    comp = sub.add_parser("compose", help="write params.yaml from conf/")
    comp.add_argument("--out", type=Path, default=REPO_ROOT / "params.yaml")
    comp.add_argument("overrides", nargs="*", help="Hydra overrides, e.g. experiment=smoke")
    args = parser.parse_args(argv)
    compose_params(args.out, args.overrides)


if __name__ == "__main__":
    _main()
