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
from collections.abc import Callable
from pathlib import Path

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
            return task(validated(cfg, _config_source()))
        except KeyboardInterrupt as err:
            signum = err.signum if isinstance(err, Interrupted) else signal.SIGINT
            print(f"error: stopped by {signal.Signals(signum).name}; run the stage again to resume", file=sys.stderr)
            sys.exit(128 + int(signum))
        except Exception as err:  # noqa: BLE001 - only InputError (maybe wrapped) is ours
            cause = err if isinstance(err, InputError) else err.__cause__
            if not isinstance(cause, InputError):  # e.g. raised inside hydra's instantiate
                raise
            print(f"error: {cause}", file=sys.stderr)
            sys.exit(2)

    app = hydra.main(version_base="1.3", config_path=str(CONF_DIR), config_name=CONFIG_NAME)(guarded)

    @functools.wraps(task)
    def main(cfg_passthrough: DictConfig | None = None) -> object:
        if cfg_passthrough is None:
            _check_command_line()
        return app(cfg_passthrough)

    return main


def _check_command_line() -> None:
    """Compose this command line's config once and check it; a bad key or value exits 2 in one line.

    Hydra's own composition error is several lines (and ``--cfg job`` prints a config
    without running the stage, so without this a ``+key=value`` typo would pass); a
    sweep (-m) is checked job by job at stage start instead.
    """
    from hydra import compose as hydra_compose
    from hydra import initialize_config_dir
    from hydra._internal.utils import get_args_parser
    from hydra.errors import HydraException

    from marstrav.schema import register

    args, _ = get_args_parser().parse_known_args()
    if args.multirun or args.help or args.hydra_help or args.info or args.shell_completion:
        return
    config_dir = Path(args.config_dir).resolve() if args.config_dir else CONF_DIR
    config_name = args.config_name or CONFIG_NAME
    source = "conf/" if config_name == CONFIG_NAME else f"{config_name}.yaml"
    register()
    try:
        with initialize_config_dir(str(config_dir), version_base="1.3"):
            cfg = hydra_compose(config_name=config_name, overrides=list(args.overrides))
        validated(cfg, source)
    except InputError as err:
        print(f"error: {err}", file=sys.stderr)
        sys.exit(2)
    except HydraException as err:
        print(f"error: {composition_error_line(err)}", file=sys.stderr)
        sys.exit(2)


def _config_source() -> str:
    """The file a stage's config came from: params.yaml under DVC, else conf/."""
    from hydra.core.hydra_config import HydraConfig

    try:
        name = HydraConfig.get().job.config_name
    except ValueError:  # not inside a Hydra app
        return "config"
    return "conf/" if name == CONFIG_NAME else f"{name}.yaml"


def validated(cfg: DictConfig, source: str = "config") -> DictConfig:
    """``cfg`` merged onto the schema (marstrav.schema) and every section's checks run.

    Composition from conf/ has merged onto the schema already; a stage that runs from
    params.yaml (``-cn params``, plain YAML) has not, so a hand-edited params.yaml, or
    a key added with ``+key=value``, is checked here, at stage start: an unknown key, a
    wrong type or a value out of range is an `InputError` naming ``source`` and the key.
    """
    from omegaconf import OmegaConf
    from omegaconf.errors import OmegaConfBaseException

    from marstrav.config_types import key_and_cause
    from marstrav.errors import ConfigError
    from marstrav.schema import MarstravConfig

    try:
        # as plain containers: a node that Hydra typed (or opened, for +key=value) merges unchecked
        merged = OmegaConf.merge(OmegaConf.structured(MarstravConfig), OmegaConf.to_container(cfg))
        # build every typed section, which runs its __post_init__ checks; on a resolved copy,
        # as OmegaConf's to_object cannot follow an absolute interpolation inside a nested
        # dataclass's list (labels.gravity_world_mps2 -> sim.gravity_mps2); the stage keeps
        # its config's interpolations as Hydra gave them
        OmegaConf.to_object(
            OmegaConf.merge(OmegaConf.structured(MarstravConfig), OmegaConf.to_container(cfg, resolve=True))
        )
    except OmegaConfBaseException as err:
        key, cause = key_and_cause(err)
        raise ConfigError(key, cause, source) from None
    except ConfigError as err:
        raise ConfigError(err.key, err.cause.removeprefix(f"{err.key}: "), source) from None
    OmegaConf.set_struct(merged, True)  # as Hydra leaves a composition: a misspelt read fails
    return merged


def compose(overrides: list[str] | None = None, config_name: str = CONFIG_NAME) -> DictConfig:
    """Compose `conf/` in-process (tests, notebooks), interpolations resolved, checked (`validated`)."""
    from hydra import compose as hydra_compose
    from hydra import initialize_config_dir
    from omegaconf import OmegaConf

    from marstrav.schema import register

    register()
    with initialize_config_dir(str(CONF_DIR), version_base="1.3"):
        cfg = hydra_compose(config_name=config_name, overrides=list(overrides or []))
    OmegaConf.resolve(cfg)
    return validated(cfg, "conf/")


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
    from marstrav.schema import register

    register()
    with initialize_config_dir(str(CONF_DIR), version_base=None):
        cfg = hydra_compose(config_name=CONFIG_NAME, overrides=list(overrides or []))
    OmegaConf.resolve(cfg)
    validated(cfg, "conf/")  # what composition cannot check: +key=value additions, ranges
    with atomic_path(out) as tmp:
        tmp.write_text(OmegaConf.to_yaml(cfg), encoding="utf-8")


def _main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(prog="python -m marstrav.config")
    sub = parser.add_subparsers(dest="command", required=True)
    comp = sub.add_parser("compose", help="write params.yaml from conf/")
    comp.add_argument("--out", type=Path, default=REPO_ROOT / "params.yaml")
    comp.add_argument("overrides", nargs="*", help="Hydra overrides, e.g. experiment=smoke")
    args = parser.parse_args(argv)
    try:
        compose_params(args.out, args.overrides)
    except InputError as err:
        print(f"error: {err}", file=sys.stderr)
        sys.exit(2)
    except Exception as err:  # noqa: BLE001 - Hydra's composition errors, as one line
        from hydra.errors import HydraException

        if not isinstance(err, HydraException):
            raise
        print(f"error: {composition_error_line(err)}", file=sys.stderr)
        sys.exit(2)


def composition_error_line(err: BaseException) -> str:
    """Hydra's composition error as one line: the file (if any), the key, the cause."""
    import re

    from marstrav.config_types import key_and_cause

    key, cause = key_and_cause(err)
    first = str(err).strip().splitlines()[0] if str(err).strip() else ""
    where = re.match(r"In '([^']+)'", first)
    source = f"conf/{where.group(1)}.yaml: " if where else ""
    if not key:  # e.g. "Could not override 'x.y'": Hydra's own line names the key
        return f"{source}{first}"
    return f"{source}{key}: {cause}"


if __name__ == "__main__":
    _main()
