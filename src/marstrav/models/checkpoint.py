"""A training checkpoint's weights: the frozen image encoder left out (it is rebuilt from
config; its cache key is stored instead) and put back, and a checkpoint (or a
`models.weights` file) loaded into a network built from the same config."""

from __future__ import annotations

from pathlib import Path

import torch

from marstrav.errors import InputError, unreadable_file_cause
from marstrav.models.costmap_net import CostmapNet
from marstrav.models.weights import is_weights_file, read_weights

_FROZEN_PREFIX = "network.image_encoder."

# The weights a checkpoint holds: "state_dict", and with weight averaging the trained
# (not averaged) weights too, which a resumed run continues from.
_WEIGHT_KEYS = ("state_dict", "current_model_state")


def strip_frozen_encoder(checkpoint: dict, encoder_key: str | None) -> None:
    if encoder_key is None:
        return
    for state in (checkpoint[k] for k in _WEIGHT_KEYS if k in checkpoint):
        for key in [k for k in state if k.startswith(_FROZEN_PREFIX)]:
            del state[key]
    checkpoint["image_encoder_cache_key"] = encoder_key


def restore_frozen_encoder(checkpoint: dict, network: CostmapNet, encoder_key: str | None) -> None:
    saved_key = checkpoint.get("image_encoder_cache_key")
    if saved_key is None:
        return
    if saved_key != encoder_key:
        raise ValueError(
            "checkpoint was trained with another image encoder (weights or preprocessing "
            f"differ: cache key {saved_key[:12]} vs {str(encoder_key)[:12]})"
        )
    encoder_state = {_FROZEN_PREFIX + k: v for k, v in network.image_encoder.state_dict().items()}
    for key in _WEIGHT_KEYS:
        if key in checkpoint:
            checkpoint[key].update(encoder_state)


def read_checkpoint(checkpoint_path: str | Path) -> dict:
    """A training checkpoint (or a `models.weights` file) as a dict; one line if unreadable."""
    path = Path(checkpoint_path)
    if not path.is_file():
        raise InputError(path, "checkpoint does not exist")
    if is_weights_file(path):
        return read_weights(path)
    try:
        return torch.load(path, map_location="cpu", weights_only=True)
    except Exception as error:  # truncated, foreign or not tensors: one line, no torch advice
        raise InputError(
            path, f"cannot read the checkpoint: {unreadable_file_cause(error)}; retrain it (dvc repro train@<variant>)"
        ) from None


def load_network_weights(network: CostmapNet, checkpoint_path: str | Path) -> CostmapNet:
    """Loads a training checkpoint's weights (or a weights-only `.safetensors` file of
    `models.weights`) into a network built from the same config."""
    checkpoint = read_checkpoint(checkpoint_path)
    key = None if network.image_encoder is None else network.image_encoder.cache_key()
    restore_frozen_encoder(checkpoint, network, key)
    prefix = "network."
    network.load_state_dict(
        {k[len(prefix) :]: v for k, v in checkpoint["state_dict"].items() if k.startswith(prefix)}, strict=True
    )
    return network
