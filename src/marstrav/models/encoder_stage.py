"""The `encoder` stage: build the chosen frozen image encoder once, before training.

For the packaged DINOv2 this converts the wheel's ONNX weights into
``<paths.encoders>/dinov2_s14_pkg_<sha256[:16]>/`` (marstrav.models.packaged_dinov2);
a local DINOv3 is read and checked; the random encoder needs nothing. Every choice
writes ``<paths.encoders>/encoder.json``, what the training runs will load.
"""

from __future__ import annotations

import logging

from omegaconf import DictConfig, OmegaConf

from marstrav.io.files import write_json
from marstrav.layout import Layout
from marstrav.models.costmap_net import build_image_encoder

log = logging.getLogger(__name__)


def run_encoder_stage(cfg: DictConfig) -> dict:
    layout = Layout.from_paths(cfg.paths)
    layout.encoders.mkdir(parents=True, exist_ok=True)
    encoder = build_image_encoder(OmegaConf.to_container(cfg.image_encoder, resolve=True))
    description = {
        **encoder.describe(),
        "embedding_dim": int(encoder.embedding_dim),
        "parameters": sum(p.numel() for p in encoder.parameters()),
        "cache_key": encoder.cache_key(),
    }
    write_json(layout.encoder_description, description)
    log.info(
        "image encoder %s (pretrained %s): %d parameters, cache key %s",
        description["name"],
        description["pretrained"],
        description["parameters"],
        description["cache_key"][:16],
    )
    return description
