"""Typed configs for tests, from the composed `conf/`: the one place defaults live.

The config dataclasses hold no defaults (every value is in conf/), so a test that
needs, say, the labels' TC settings takes them from the composition and changes only
what it is about: ``typed_config("labels", domain="time")``.
"""

from __future__ import annotations

import dataclasses
import functools

from omegaconf import OmegaConf


@functools.lru_cache(maxsize=8)
def _composed(overrides: tuple[str, ...]):
    from marstrav.config import compose

    return compose(list(overrides))


def typed_config(key: str, *overrides: str, **changes):
    """The section ``key`` (e.g. "labels", "labels.bgk", "sim") of conf/ composed with
    ``overrides`` (Hydra syntax), as its dataclass, with ``changes`` replaced (and
    checked again). A fresh object each call."""
    node = OmegaConf.select(_composed(tuple(overrides)), key, throw_on_missing=True)
    if node is None:
        raise KeyError(f"no config section {key!r}")
    config = OmegaConf.to_object(node)
    return dataclasses.replace(config, **changes) if changes else config


# A tiny random-init image encoder for tests (conf/image_encoder/random.yaml shrunk):
# 2 layers, 32 wide, 32 x 32 px images; seconds to build and run on a CPU.
TINY_ENCODER = (
    "image_encoder=random",
    "image_encoder.hidden_size=32",
    "image_encoder.num_hidden_layers=2",
    "image_encoder.num_attention_heads=2",
    "image_encoder.intermediate_size=64",
    "image_encoder.image_size_px=32",
)
