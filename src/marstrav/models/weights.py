"""A trained network's weights alone, as a safetensors file (the MLflow model's artifact).

A Lightning checkpoint holds the weights and the optimiser's state (Adam's two moments
double its size), the lr schedule and the callbacks'. Inference needs the first only:
`write_weights` keeps the checkpoint's ``state_dict`` (the frozen image encoder already
left out, `models.checkpoint.strip_frozen_encoder`) and puts the encoder's cache key in the
file's metadata; `read_weights` gives back the checkpoint's own layout, so
`models.checkpoint.load_network_weights` loads either file the same way.
"""

from __future__ import annotations

from pathlib import Path

from marstrav.errors import InputError, unreadable_file_cause

ENCODER_KEY = "image_encoder_cache_key"  # the checkpoint's key, and the file's metadata key


def write_weights(checkpoint: dict, path: str | Path) -> Path:
    """The checkpoint's ``state_dict`` (keys as the module names them, ``network.*``)
    and its image-encoder cache key -> a safetensors file."""
    from safetensors.torch import save_file

    tensors = {key: value.detach().cpu().contiguous() for key, value in checkpoint["state_dict"].items()}
    metadata = {ENCODER_KEY: checkpoint[ENCODER_KEY]} if checkpoint.get(ENCODER_KEY) else None
    save_file(tensors, str(path), metadata=metadata)
    return Path(path)


def read_weights(path: str | Path) -> dict:
    """A safetensors file of `write_weights` as a checkpoint: {"state_dict": ..., and
    "image_encoder_cache_key" when it has one}. An unreadable file is an InputError."""
    from safetensors import safe_open

    try:
        with safe_open(str(path), framework="pt", device="cpu") as weights:
            state = {key: weights.get_tensor(key) for key in weights.keys()}
            metadata = weights.metadata() or {}
    except Exception as error:  # truncated or not safetensors: one line
        raise InputError(path, f"cannot read the weights: {unreadable_file_cause(error)}") from None
    checkpoint: dict = {"state_dict": state}
    if metadata.get(ENCODER_KEY):
        checkpoint[ENCODER_KEY] = metadata[ENCODER_KEY]
    return checkpoint


def is_weights_file(path: str | Path) -> bool:
    return Path(path).suffix == ".safetensors"
