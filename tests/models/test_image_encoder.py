"""DINOv3 encoder: local weight loading (HF folder, official .pth), errors, frozen, preprocessing.

A tiny DINOv3 (2 layers, hidden 32) stands in for ViT-S/16; nothing is downloaded.
"""

import logging

import pytest
import torch
from transformers import DINOv3ViTConfig, DINOv3ViTModel

from marstrav.errors import InputError
from marstrav.models.image_encoder import IMAGENET_MEAN, IMAGENET_STD, DinoV3ImageEncoder, WeightsError

torch.set_num_threads(2)

TINY = dict(
    hidden_size=32,
    num_hidden_layers=2,
    num_attention_heads=2,
    intermediate_size=64,
    patch_size=16,
    num_register_tokens=4,
)
IMAGE_PX = 32


def tiny_reference(seed=7):
    torch.manual_seed(seed)
    config = DINOv3ViTConfig(**TINY, image_size=IMAGE_PX)
    model = DINOv3ViTModel(config).eval()
    with torch.no_grad():  # non-trivial layer scales and biases, so a mis-mapped key shows
        for parameter in model.parameters():
            parameter.add_(0.05 * torch.randn_like(parameter))
    return model


def reference_embedding(model, image):
    mean = torch.tensor(IMAGENET_MEAN).view(1, 3, 1, 1)
    std = torch.tensor(IMAGENET_STD).view(1, 3, 1, 1)
    with torch.no_grad():
        return model(pixel_values=(image - mean) / std).pooler_output


def to_official_layout(model):
    """The state dict as the official DINOv3 repository writes it (fused qkv, blocks.N)."""
    hf = model.state_dict()
    official = {
        "cls_token": hf["embeddings.cls_token"],
        "mask_token": hf["embeddings.mask_token"].squeeze(1),
        "storage_tokens": hf["embeddings.register_tokens"],
        "patch_embed.proj.weight": hf["embeddings.patch_embeddings.weight"],
        "patch_embed.proj.bias": hf["embeddings.patch_embeddings.bias"],
        "norm.weight": hf["norm.weight"],
        "norm.bias": hf["norm.bias"],
        "rope_embed.periods": torch.ones(TINY["hidden_size"] // TINY["num_attention_heads"] // 4),
    }
    for n in range(TINY["num_hidden_layers"]):
        hf_layer, block = f"model.layer.{n}", f"blocks.{n}"
        attention = f"{hf_layer}.attention"
        official[f"{block}.attn.qkv.weight"] = torch.cat([hf[f"{attention}.{p}_proj.weight"] for p in "qkv"])
        zero_key_bias = torch.zeros(TINY["hidden_size"])
        official[f"{block}.attn.qkv.bias"] = torch.cat(
            [hf[f"{attention}.q_proj.bias"], zero_key_bias, hf[f"{attention}.v_proj.bias"]]
        )
        official[f"{block}.attn.qkv.bias_mask"] = torch.ones(3 * TINY["hidden_size"])
        official[f"{block}.attn.proj.weight"] = hf[f"{attention}.o_proj.weight"]
        official[f"{block}.attn.proj.bias"] = hf[f"{attention}.o_proj.bias"]
        for norm in ("norm1", "norm2"):
            for kind in ("weight", "bias"):
                official[f"{block}.{norm}.{kind}"] = hf[f"{hf_layer}.{norm}.{kind}"]
        official[f"{block}.ls1.gamma"] = hf[f"{hf_layer}.layer_scale1.lambda1"]
        official[f"{block}.ls2.gamma"] = hf[f"{hf_layer}.layer_scale2.lambda1"]
        for ours, theirs in (("fc1", "up_proj"), ("fc2", "down_proj")):
            for kind in ("weight", "bias"):
                official[f"{block}.mlp.{ours}.{kind}"] = hf[f"{hf_layer}.mlp.{theirs}.{kind}"]
    return official


@pytest.fixture
def image():
    torch.manual_seed(0)
    return torch.rand(2, 3, IMAGE_PX, IMAGE_PX)


def test_hugging_face_folder_round_trip(tmp_path, image):
    reference = tiny_reference()
    reference.save_pretrained(tmp_path)
    encoder = DinoV3ImageEncoder(weights_path=tmp_path, image_size_px=IMAGE_PX, **TINY)
    assert encoder.pretrained is True and encoder.embedding_dim == 32
    assert torch.equal(encoder(image), reference_embedding(reference, image))


def test_official_checkpoint_round_trip(tmp_path, image):
    reference = tiny_reference()
    checkpoint = tmp_path / "dinov3_tiny_pretrain.pth"
    torch.save(to_official_layout(reference), checkpoint)
    encoder = DinoV3ImageEncoder(weights_path=checkpoint, image_size_px=IMAGE_PX, **TINY)
    torch.testing.assert_close(encoder(image), reference_embedding(reference, image), rtol=0, atol=1e-6)
    # The same, wrapped in a training checkpoint as the official trainer saves it.
    teacher = {f"backbone.{k}": v for k, v in to_official_layout(reference).items()}
    teacher["dino_head.mlp.0.weight"] = torch.zeros(4, 32)  # heads beside the ViT are dropped
    torch.save({"teacher": teacher}, checkpoint)
    wrapped = DinoV3ImageEncoder(weights_path=checkpoint, image_size_px=IMAGE_PX, **TINY)
    torch.testing.assert_close(wrapped(image), encoder(image), rtol=0, atol=0)


def test_missing_path_is_a_clear_error(tmp_path):
    missing = tmp_path / "no_such_weights"
    with pytest.raises(FileNotFoundError, match="no_such_weights"):
        DinoV3ImageEncoder(weights_path=missing, **TINY)


def test_folder_of_another_architecture_is_refused(tmp_path):
    tiny_reference().save_pretrained(tmp_path)
    declared = dict(TINY, hidden_size=48, num_attention_heads=3)
    with pytest.raises(ValueError, match=r"wrong architecture.*hidden_size 32 != expected 48") as error:
        DinoV3ImageEncoder(weights_path=tmp_path, **declared)
    assert str(tmp_path) in str(error.value)


def test_checkpoint_with_wrong_shapes_is_refused(tmp_path):
    checkpoint = tmp_path / "vit_wrong.pth"
    torch.save(to_official_layout(tiny_reference()), checkpoint)
    with pytest.raises(ValueError, match=r"vit_wrong\.pth.*shape mismatch"):
        DinoV3ImageEncoder(weights_path=checkpoint, **dict(TINY, hidden_size=64, num_attention_heads=2))
    with pytest.raises(ValueError, match=r"vit_wrong\.pth.*missing"):
        DinoV3ImageEncoder(weights_path=checkpoint, **dict(TINY, num_hidden_layers=3))


def test_unreadable_file_is_refused(tmp_path):
    junk = tmp_path / "junk.pth"
    junk.write_bytes(b"not a checkpoint")
    with pytest.raises(ValueError, match="junk.pth"):
        DinoV3ImageEncoder(weights_path=junk, **TINY)


@pytest.mark.parametrize(
    ("name", "damage", "cause"),
    [
        (
            "random.pth",
            lambda p, good: p.write_bytes(bytes(range(256)) * 8),
            "cannot read DINOv3 weights: not a PyTorch tensor file (not a zip checkpoint, or it holds objects other than tensors)",
        ),
        (
            "cut.pth",
            lambda p, good: p.write_bytes(good[: len(good) // 2]),
            "cannot read DINOv3 weights: truncated or corrupt (its zip directory is missing)",
        ),
        (
            "objects.pth",
            lambda p, good: torch.save({"callable": print}, p),
            "cannot read DINOv3 weights: not a PyTorch tensor file (not a zip checkpoint, or it holds objects other than tensors)",
        ),
        ("missing.pth", None, "DINOv3 weights not found: the path does not exist"),
    ],
)
def test_bad_weights_are_one_line_input_errors_without_torchs_advice(tmp_path, name, damage, cause):
    good_file = tmp_path / "good.pth"
    torch.save(to_official_layout(tiny_reference()), good_file)
    bad = tmp_path / name
    if damage is not None:
        damage(bad, good_file.read_bytes())
    with pytest.raises(WeightsError) as error:
        DinoV3ImageEncoder(weights_path=bad, **TINY)
    assert isinstance(error.value, InputError)
    assert str(error.value) == f"{bad}: {cause}"
    assert "weights_only" not in str(error.value)


def test_a_cut_safetensors_file_in_a_folder_names_the_file(tmp_path):
    tiny_reference().save_pretrained(tmp_path)
    weights = tmp_path / "model.safetensors"
    weights.write_bytes(weights.read_bytes()[:100])
    with pytest.raises(WeightsError) as error:
        DinoV3ImageEncoder(weights_path=tmp_path, **TINY)
    assert str(error.value).startswith(f"{weights}: cannot read DINOv3 weights: ")
    assert "\n" not in str(error.value)


def test_random_init_is_seeded_loud_and_leaves_global_rng_alone(caplog, image):
    torch.manual_seed(123)
    state = torch.get_rng_state()
    with caplog.at_level(logging.WARNING, logger="marstrav.models.image_encoder"):
        first = DinoV3ImageEncoder(seed=0, image_size_px=IMAGE_PX, **TINY)
    assert torch.equal(torch.get_rng_state(), state)
    assert "RANDOM INIT" in caplog.text and first.pretrained is False
    second = DinoV3ImageEncoder(seed=0, image_size_px=IMAGE_PX, **TINY)
    other = DinoV3ImageEncoder(seed=1, image_size_px=IMAGE_PX, **TINY)
    assert torch.equal(first(image), second(image))
    assert not torch.equal(first(image), other(image))
    assert first.cache_key() == second.cache_key() != other.cache_key()


def test_encoder_is_frozen_and_stays_in_eval_mode(image):
    encoder = DinoV3ImageEncoder(image_size_px=IMAGE_PX, **TINY)
    encoder.train()
    assert not encoder.vit.training
    assert all(not p.requires_grad for p in encoder.parameters())
    embedding = encoder(image)
    assert embedding.shape == (2, 32) and not embedding.requires_grad
    assert torch.equal(embedding, encoder(image))  # no RoPE jitter, no dropout


def test_preprocessing_resizes_and_normalises_with_imagenet_statistics():
    encoder = DinoV3ImageEncoder(image_size_px=IMAGE_PX, **TINY)
    mean_grey = torch.tensor(IMAGENET_MEAN).view(1, 3, 1, 1).expand(1, 3, 45, 80)
    pixels = encoder.preprocess(mean_grey)
    assert pixels.shape == (1, 3, IMAGE_PX, IMAGE_PX)
    torch.testing.assert_close(pixels, torch.zeros_like(pixels))
    white = encoder.preprocess(torch.ones(1, 3, IMAGE_PX, IMAGE_PX))
    # (1 - 0.485) / 0.229 = 2.2489..., (1 - 0.456) / 0.224 = 2.4286..., (1 - 0.406) / 0.225 = 2.64.
    torch.testing.assert_close(white[0, :, 0, 0], torch.tensor([2.248908, 2.428571, 2.64]))
    with pytest.raises(ValueError, match="float"):
        encoder.preprocess(torch.ones(1, 3, 8, 8, dtype=torch.uint8))
