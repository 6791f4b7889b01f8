"""What a config dataclass checks that Hydra's structured configs cannot express.

OmegaConf types a ``tuple[float, float]`` field as a list of floats of any length and
hands it to the dataclass as a list; `fixed_tuples` turns such fields back into tuples
of the annotated length, so a config compares, hashes and prints as written.
"""

from __future__ import annotations

import functools
import types
import typing
from typing import TypeVar

from marstrav.errors import ConfigError

T = TypeVar("T")


@functools.cache
def _tuple_lengths(cls: type) -> dict[str, int | None]:
    """Field name -> length of its tuple annotation (None: ``tuple[X, ...]``)."""
    lengths = {}
    for name, hint in typing.get_type_hints(cls).items():
        options = typing.get_args(hint) if typing.get_origin(hint) in (typing.Union, types.UnionType) else (hint,)
        for option in options:
            if typing.get_origin(option) is tuple:
                args = typing.get_args(option)
                lengths[name] = None if len(args) == 2 and args[1] is Ellipsis else len(args)
    return lengths


def fixed_tuples(config, section: str) -> None:
    """Make every tuple-annotated field of ``config`` a tuple; check its length."""
    for name, length in _tuple_lengths(type(config)).items():
        value = getattr(config, name)
        if value is None or isinstance(value, (str, bytes)):
            continue
        value = tuple(value)
        if length is not None and len(value) != length:
            raise ConfigError(f"{section}.{name}", f"needs {length} values, got {len(value)}: {list(value)}")
        object.__setattr__(config, name, value)


def check(ok: bool, key: str, cause: str) -> None:
    """Raise `ConfigError` naming ``key`` unless ``ok``."""
    if not ok:
        raise ConfigError(key, cause)


def key_and_cause(err: BaseException, prefix: str = "") -> tuple[str, str]:
    """(full key, first line of the cause) of an OmegaConf or Hydra config error.

    Hydra wraps a merge error of a config file in a message of several lines (the file,
    the cause, then OmegaConf's ``full_key: ...`` lines); the key is read from there.
    """
    cause = err
    while getattr(cause, "__cause__", None) is not None and not getattr(cause, "full_key", None):
        cause = cause.__cause__
    lines = [line.strip() for line in str(getattr(cause, "msg", None) or cause).strip().splitlines()]
    key = getattr(cause, "full_key", None)
    if not key:
        key = next((line.split(":", 1)[1].strip() for line in lines if line.startswith("full_key:")), None)
        lines = [
            line
            for line in lines
            if line and not line.startswith(("In '", "full_key:", "object_type=", "reference_type="))
        ] or lines
    return ".".join(k for k in (prefix, str(key) if key else "") if k), lines[0] if lines else type(cause).__name__


def to_typed(node, cls: type[T], section: str) -> T:
    """A config section (a DictConfig or a mapping) as its dataclass ``cls``.

    The section is merged onto the schema (unknown keys and wrong types are refused),
    then built, which runs the dataclass's own checks. Errors are `ConfigError` naming
    ``section.key``.
    """
    from omegaconf import DictConfig, OmegaConf
    from omegaconf.errors import OmegaConfBaseException

    try:
        if isinstance(node, DictConfig):  # resolved where it sits: ${sim.gravity_mps2} needs its root
            node = OmegaConf.to_container(node, resolve=True)
        return OmegaConf.to_object(OmegaConf.merge(OmegaConf.structured(cls), node))
    except OmegaConfBaseException as err:
        raise ConfigError(*key_and_cause(err, section)) from None
