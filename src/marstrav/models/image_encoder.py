"""Frozen DINOv3 image encoder: F_I = DINOv3(I), F_I in R^{B x d}, d = 384 (ViT-S/16).

Paper, "Image Feature Extraction". The embedding is the CLS token after the final
layer norm (transformers' ``pooler_output``). The encoder is frozen here (the paper
trains end to end), so embeddings of clean images can be computed once and cached.

Preprocessing (what the cache key covers): an RGB image (B, 3, H, W) with values in
[0, 1] is resized to 224 x 224 px (bilinear, antialiased, aspect ratio not kept, as
the DINOv3 image processor does) and normalised with the ImageNet mean
(0.485, 0.456, 0.406) and std (0.229, 0.224, 0.225) that DINOv3 was trained with.

Weights come from a local path only, never from the network:
- a Hugging Face folder (``config.json`` + ``model.safetensors`` or a sharded index),
- a single ``.safetensors`` file with Hugging Face key names,
- an official checkpoint (``dinov3_vits16_pretrain_lvd1689m-08c60483.pth``), whose
  keys are mapped as transformers' ``convert_dinov3_vit_to_hf.py`` does.
Without a path the same architecture runs from a fixed, seeded random init, with a
loud warning; ``pretrained`` says which one a run used. Missing, unreadable or
ill-fitting weights raise `WeightsError` (an `InputError`: one line naming the file).
"""

from __future__ import annotations

import hashlib
import json
import logging
import re
from pathlib import Path

import torch
from torch import nn
from torch.nn import functional as F
from transformers import DINOv3ViTConfig, DINOv3ViTModel

from marstrav.errors import InputError, unreadable_file_cause

log = logging.getLogger(__name__)


class WeightsError(InputError, ValueError):
    """Image-encoder weights that cannot be read or do not fit the declared model."""


class WeightsNotFoundError(WeightsError, FileNotFoundError):
    """The weights path does not exist."""


IMAGENET_MEAN = (0.485, 0.456, 0.406)
IMAGENET_STD = (0.229, 0.224, 0.225)

# Architecture fields a checkpoint must agree on (they fix the tensor shapes).
_SHAPE_FIELDS = (
    "hidden_size",
    "num_hidden_layers",
    "num_attention_heads",
    "intermediate_size",
    "patch_size",
    "num_register_tokens",
)


class FrozenImageEncoder(nn.Module):
    """A frozen ViT behind one interface: forward(image (B, 3, H, W) in [0, 1]) -> CLS (B, d).

    ``vit`` is a transformers model whose ``pooler_output`` is the CLS token after the
    final layer norm. ``name``, ``pretrained`` and ``weights_sha256`` say which
    weights ran (MLflow tags and the report); ``caveat`` is a line the report keeps.
    """

    def __init__(
        self,
        vit: nn.Module,
        image_size_px: int,
        name: str,
        pretrained: bool,
        weights_sha256: str | None = None,
        caveat: str | None = None,
    ) -> None:
        super().__init__()
        self.vit = vit
        self.vit.requires_grad_(False)
        self.vit.eval()
        self.name = name
        self.pretrained = pretrained
        self.weights_sha256 = weights_sha256
        self.caveat = caveat
        self.image_size_px = image_size_px
        self.embedding_dim = self.vit.config.hidden_size
        self.register_buffer("pixel_mean", torch.tensor(IMAGENET_MEAN).view(1, 3, 1, 1), persistent=False)
        self.register_buffer("pixel_std", torch.tensor(IMAGENET_STD).view(1, 3, 1, 1), persistent=False)

    def train(self, mode: bool = True) -> FrozenImageEncoder:
        # Frozen: stay in eval mode (DINOv3 jitters its RoPE coordinates in training mode).
        super().train(mode)
        self.vit.eval()
        return self

    def preprocess(self, image: torch.Tensor) -> torch.Tensor:
        """(B, 3, H, W) RGB in [0, 1] -> normalised (B, 3, S, S) pixel values, S = image_size_px."""
        if image.ndim != 4 or image.shape[1] != 3 or not image.is_floating_point():
            raise ValueError(f"image must be float (B, 3, H, W) RGB in [0, 1], got {tuple(image.shape)} {image.dtype}")
        size = (self.image_size_px, self.image_size_px)
        if tuple(image.shape[-2:]) != size:
            image = F.interpolate(image, size=size, mode="bilinear", align_corners=False, antialias=True)
        return (image - self.pixel_mean) / self.pixel_std

    @torch.no_grad()
    def forward(self, image: torch.Tensor) -> torch.Tensor:
        pixels = self.preprocess(image).to(next(self.vit.parameters()).dtype)
        return self.vit(pixel_values=pixels).pooler_output

    def describe(self) -> dict:
        """Which encoder ran, for tags and the report."""
        return {
            "name": self.name,
            "pretrained": self.pretrained,
            "weights_sha256": self.weights_sha256,
            "image_size_px": self.image_size_px,
            "caveat": self.caveat,
        }

    def cache_key(self) -> str:
        """SHA-256 over the weights and the preprocessing: a cached embedding is valid
        only while this key is unchanged."""
        digest = hashlib.sha256()
        recipe = {"image_size_px": self.image_size_px, "mean": IMAGENET_MEAN, "std": IMAGENET_STD}
        digest.update(json.dumps(recipe, sort_keys=True).encode())
        for name, tensor in sorted(self.vit.state_dict().items()):
            digest.update(name.encode())
            digest.update(tensor.detach().cpu().contiguous().view(torch.uint8).numpy().tobytes())
        return digest.hexdigest()


class DinoV3ImageEncoder(FrozenImageEncoder):
    """Frozen DINOv3 ViT; forward(image (B, 3, H, W) in [0, 1]) -> CLS embedding (B, d).

    The defaults are the published ViT-S/16 shape (hidden 384, 12 layers, 6 heads,
    MLP 1536, patch 16, 4 register tokens; about 21.6M parameters).
    """

    def __init__(
        self,
        weights_path: str | Path | None = None,
        hidden_size: int = 384,
        num_hidden_layers: int = 12,
        num_attention_heads: int = 6,
        intermediate_size: int = 1536,
        patch_size: int = 16,
        num_register_tokens: int = 4,
        image_size_px: int = 224,
        seed: int = 0,
        attn_implementation: str = "sdpa",
        name: str | None = None,
        caveat: str | None = None,
    ) -> None:
        declared = DINOv3ViTConfig(
            hidden_size=hidden_size,
            num_hidden_layers=num_hidden_layers,
            num_attention_heads=num_attention_heads,
            intermediate_size=intermediate_size,
            patch_size=patch_size,
            num_register_tokens=num_register_tokens,
            image_size=image_size_px,
        )
        if weights_path is None:
            log.warning(
                "DINOv3 image encoder: NO WEIGHTS GIVEN (image_encoder.weights_path is null); "
                "using a FIXED RANDOM INIT (seed %d). Image embeddings carry no pretrained "
                "semantics; this run is tagged pretrained=False.",
                seed,
            )
            vit = _seeded_random_model(declared, seed, attn_implementation)
        else:
            vit = load_dinov3_weights(weights_path, declared, attn_implementation)
        pretrained = weights_path is not None
        super().__init__(
            vit,
            image_size_px,
            name=name or ("dinov3_local" if pretrained else "random"),
            pretrained=pretrained,
            caveat=caveat,
        )
        self.weights_path = None if weights_path is None else str(weights_path)
        self.seed = seed


def _seeded_random_model(config: DINOv3ViTConfig, seed: int, attn_implementation: str) -> DINOv3ViTModel:
    config._attn_implementation = attn_implementation
    # A private RNG stream: the same seed gives the same encoder, and the caller's
    # global RNG state is left as it was.
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(seed)
        return DINOv3ViTModel(config)


def load_dinov3_weights(
    path: str | Path, declared: DINOv3ViTConfig, attn_implementation: str = "sdpa"
) -> DINOv3ViTModel:
    """Builds a DINOv3ViTModel and loads local weights into it, strictly.

    Raises `WeightsNotFoundError` when ``path`` does not exist, `WeightsError` (naming the
    path and the cause) when the weights are unreadable or do not fit the architecture.
    """
    path = Path(path)
    if not path.exists():
        raise WeightsNotFoundError(path, "DINOv3 weights not found: the path does not exist")
    if path.is_dir():
        config = _read_folder_config(path, declared)
        state_dict = _read_folder_weights(path)
    else:
        config = declared
        state_dict = _read_checkpoint_file(path)
    config._attn_implementation = attn_implementation
    with torch.random.fork_rng(devices=[]):
        model = DINOv3ViTModel(config)
    _load_strict(model, hf_state_dict(state_dict), path, config)
    return model


def _read_folder_config(folder: Path, declared: DINOv3ViTConfig) -> DINOv3ViTConfig:
    config_file = folder / "config.json"
    if not config_file.is_file():
        raise WeightsError(folder, "not a Hugging Face model folder (no config.json)")
    try:
        model_type = json.loads(config_file.read_text()).get("model_type")
    except json.JSONDecodeError as error:
        raise WeightsError(config_file, f"not valid JSON ({error})") from error
    if model_type != "dinov3_vit":
        raise WeightsError(folder, f"config.json is model_type {model_type!r}, expected 'dinov3_vit'")
    config = DINOv3ViTConfig.from_json_file(str(config_file))
    differences = [
        f"{field} {getattr(config, field)} != expected {getattr(declared, field)}"
        for field in _SHAPE_FIELDS
        if getattr(config, field) != getattr(declared, field)
    ]
    if differences:
        raise WeightsError(folder, f"DINOv3 weights of the wrong architecture: {'; '.join(differences)}")
    config.image_size = declared.image_size
    return config


def _read_folder_weights(folder: Path) -> dict[str, torch.Tensor]:
    from safetensors.torch import load_file

    def read(file: Path) -> dict[str, torch.Tensor]:
        try:
            return load_file(str(file))
        except Exception as error:  # truncated or foreign: name the file
            raise WeightsError(file, f"cannot read DINOv3 weights: {unreadable_file_cause(error)}") from None

    single = folder / "model.safetensors"
    index = folder / "model.safetensors.index.json"
    if single.is_file():
        return read(single)
    if index.is_file():
        try:
            shards = sorted(set(json.loads(index.read_text())["weight_map"].values()))
        except (ValueError, KeyError, TypeError, AttributeError) as error:
            raise WeightsError(index, f"not a safetensors index ({type(error).__name__}: {error})") from None
        state_dict: dict[str, torch.Tensor] = {}
        for shard in shards:
            state_dict.update(read(folder / shard))
        return state_dict
    raise WeightsError(folder, "no model.safetensors (or sharded index) in the folder")


def _read_checkpoint_file(path: Path) -> dict[str, torch.Tensor]:
    try:
        if path.suffix == ".safetensors":
            from safetensors.torch import load_file

            return load_file(str(path))
        loaded = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as error:  # corrupt or foreign file: say which one
        raise WeightsError(path, f"cannot read DINOv3 weights: {unreadable_file_cause(error)}") from None
    return _unwrap_checkpoint(loaded, path)


def _unwrap_checkpoint(loaded: object, path: Path) -> dict[str, torch.Tensor]:
    """A bare state dict, or one inside a training checkpoint ('model'/'teacher')."""
    for container in ("model", "state_dict", "teacher"):
        if isinstance(loaded, dict) and isinstance(loaded.get(container), dict):
            loaded = loaded[container]
            break
    if not isinstance(loaded, dict) or not all(isinstance(v, torch.Tensor) for v in loaded.values()):
        raise WeightsError(path, "not a DINOv3 state dict (expected a mapping of names to tensors)")
    if any(key.startswith("backbone.") for key in loaded):
        # A training checkpoint: keep the ViT, drop the heads beside it.
        return {k.removeprefix("backbone."): v for k, v in loaded.items() if k.startswith("backbone.")}
    return loaded


# Official DINOv3 repository names -> transformers names (as convert_dinov3_vit_to_hf.py);
# the first matching rule applies.
_OFFICIAL_TO_HF = (
    (r"^cls_token$", "embeddings.cls_token"),
    (r"^mask_token$", "embeddings.mask_token"),
    (r"^storage_tokens$", "embeddings.register_tokens"),
    (r"^patch_embed\.proj\.", "embeddings.patch_embeddings."),
    (r"^blocks\.(\d+)\.attn\.proj\.", r"model.layer.\1.attention.o_proj."),
    (r"^blocks\.(\d+)\.attn\.", r"model.layer.\1.attention."),
    (r"^blocks\.(\d+)\.ls(\d)\.gamma$", r"model.layer.\1.layer_scale\2.lambda1"),
    (r"^blocks\.(\d+)\.mlp\.fc1\.", r"model.layer.\1.mlp.up_proj."),
    (r"^blocks\.(\d+)\.mlp\.fc2\.", r"model.layer.\1.mlp.down_proj."),
    (r"^blocks\.(\d+)\.mlp\.w1\.", r"model.layer.\1.mlp.gate_proj."),
    (r"^blocks\.(\d+)\.mlp\.w2\.", r"model.layer.\1.mlp.up_proj."),
    (r"^blocks\.(\d+)\.mlp\.w3\.", r"model.layer.\1.mlp.down_proj."),
    (r"^blocks\.(\d+)\.norm", r"model.layer.\1.norm"),
)
# Official entries with no transformers counterpart: the RoPE periods are recomputed,
# the key bias is masked to zero in the original (key_bias=False here).
_OFFICIAL_DROPPED = (r"\.bias_mask$", r"^rope_embed\.", r"^local_cls_norm\.", r"\.attn\.k_proj\.bias$")


def hf_state_dict(state_dict: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
    """Any supported key layout -> this transformers version's DINOv3ViTModel keys."""
    if any(key.startswith("blocks.") or key == "storage_tokens" for key in state_dict):
        return _official_to_hf(state_dict)
    # Hub layout (what save_pretrained writes) keeps the encoder layers at "layer.N".
    return {re.sub(r"^layer\.", "model.layer.", key): value for key, value in state_dict.items()}


def _official_to_hf(state_dict: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
    split: dict[str, torch.Tensor] = {}
    for key, value in state_dict.items():
        if ".attn.qkv." in key:
            for name, part in zip(("q_proj", "k_proj", "v_proj"), value.chunk(3, dim=0)):
                split[key.replace("qkv", name)] = part
        else:
            split[key] = value
    converted = {}
    for key, value in split.items():
        if any(re.search(pattern, key) for pattern in _OFFICIAL_DROPPED):
            continue
        for pattern, replacement in _OFFICIAL_TO_HF:
            if re.search(pattern, key):
                key = re.sub(pattern, replacement, key)
                break
        if key == "embeddings.mask_token" and value.ndim == 2:
            value = value.unsqueeze(1)  # (1, D) -> (1, 1, D)
        converted[key] = value
    return converted


def _load_strict(model: DINOv3ViTModel, state_dict, path: Path, config: DINOv3ViTConfig) -> None:
    expected = model.state_dict()
    missing = sorted(set(expected) - set(state_dict))
    unexpected = sorted(set(state_dict) - set(expected))
    mismatched = [
        f"{key} {tuple(state_dict[key].shape)} vs {tuple(expected[key].shape)}"
        for key in sorted(set(expected) & set(state_dict))
        if state_dict[key].shape != expected[key].shape
    ]
    if missing or unexpected or mismatched:
        shape = ", ".join(f"{field}={getattr(config, field)}" for field in _SHAPE_FIELDS)
        causes = []
        if mismatched:
            causes.append(f"shape mismatch ({len(mismatched)}): {', '.join(mismatched[:3])}")
        if missing:
            causes.append(f"missing ({len(missing)}): {', '.join(missing[:3])}")
        if unexpected:
            causes.append(f"unexpected ({len(unexpected)}): {', '.join(unexpected[:3])}")
        raise WeightsError(path, f"weights do not fit DINOv3 ViT ({shape}): {'; '.join(causes)}")
    model.load_state_dict(state_dict, strict=True)
