"""The `encoder` stage builds the configured encoder once and says which one it built."""

import json

from marstrav.config import compose
from marstrav.models.encoder_stage import run_encoder_stage
from marstrav.testing.config import TINY_ENCODER

TINY_RANDOM = list(TINY_ENCODER)


def test_the_stage_writes_what_it_built(tmp_path):
    cfg = compose([*TINY_RANDOM, f"paths.encoders={tmp_path}/encoders"])
    description = run_encoder_stage(cfg)
    written = json.loads((tmp_path / "encoders/encoder.json").read_text())
    assert written == description
    assert (written["name"], written["pretrained"], written["weights_sha256"]) == ("random", False, None)
    # a 2-layer ViT of width 32 (patch 16, MLP 64, 4 register tokens): worked by hand
    patch = 3 * 16 * 16 * 32 + 32
    tokens = 32 + 32 + 4 * 32  # cls, mask, registers
    norms, layer_scales = 2 * (2 * 32), 2 * 32
    attention = 4 * 32 * 32 + 3 * 32  # q, k, v, o weights; biases but the key's
    mlp = (32 * 64 + 64) + (64 * 32 + 32)
    block = norms + layer_scales + attention + mlp
    assert written["parameters"] == patch + tokens + 2 * block + 2 * 32  # + the final norm: 42,016
    assert written["embedding_dim"] == 32 and len(written["cache_key"]) == 64
    assert run_encoder_stage(cfg) == description  # same config, same bytes
