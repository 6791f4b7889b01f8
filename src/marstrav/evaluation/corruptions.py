"""Test-time input corruptions of the paper's ablation (paper, "Ablation Study").

Rows: Occluded-Image (random rectangles of the image masked), Sparse-PointCloud (30 %
of the LiDAR points dropped at random), Noisy-Inputs (Gaussian noise on image pixels
and point positions). All test-time rows run the full model's weights.

Every corruption is a pure function of batched torch tensors, images (B, 3, H, W) in
[0, 1], points (B, N, C) with x, y, z [m] first, point_valid (B, N) bool: it returns
new tensors and never edits its inputs. Random draws come from a numpy Generator and
go frame by frame, drawing only for a frame's own valid points, so a frame's corruption
depends on the generator state alone, not on the batch size, the padding or the device.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
import torch

from marstrav.configs.evaluation import OCCLUSION_FILLS, Corruption  # noqa: F401 - eval.corruptions

CORRUPTIONS = ("occluded_image", "sparse_pointcloud", "noisy_inputs")
_MAX_RECTANGLES = 10_000  # far above need: 25 % takes about 5 rectangles of 2-8 %


class ModelInputs(NamedTuple):
    """What the network is fed; `image_changed` says the cached clean embedding is stale."""

    points: torch.Tensor
    point_valid: torch.Tensor
    image: torch.Tensor | None
    image_changed: bool


def occlusion_mask(height_px: int, width_px: int, config: Corruption, rng: np.random.Generator) -> np.ndarray:
    """A (H, W) bool mask: a union of random rectangles covering round(fraction * H * W) pixels.

    Rectangles (area and aspect drawn from the config ranges, position uniform) are
    added until the target is reached; the last one is trimmed to the pixels still
    needed, taken in raster order inside it, so the count is exact to the pixel.
    """
    total = height_px * width_px
    target = int(round(config.occlusion_fraction * total))
    mask = np.zeros((height_px, width_px), dtype=bool)
    covered = 0
    log_aspect = np.log(config.occlusion_aspect_range)
    for _ in range(_MAX_RECTANGLES):
        if covered == target:
            break
        area_px = rng.uniform(*config.occlusion_rect_area_range) * total
        aspect = math.exp(rng.uniform(*log_aspect))
        rect_h = int(np.clip(round(math.sqrt(area_px * aspect)), 1, height_px))
        rect_w = int(np.clip(round(math.sqrt(area_px / aspect)), 1, width_px))
        top = int(rng.integers(0, height_px - rect_h + 1))
        left = int(rng.integers(0, width_px - rect_w + 1))
        rows, cols = np.nonzero(~mask[top : top + rect_h, left : left + rect_w])
        take = min(len(rows), target - covered)
        mask[top + rows[:take], left + cols[:take]] = True
        covered += take
    if covered < target:
        raise RuntimeError(f"occlusion_mask: {_MAX_RECTANGLES} rectangles covered {covered} of {target} pixels")
    return mask


def occlude_image(image: torch.Tensor, config: Corruption, rng: np.random.Generator) -> torch.Tensor:
    """Occluded-Image: each image (B, 3, H, W) gets its own `occlusion_mask`, filled per config."""
    batch, _, height_px, width_px = image.shape
    masks = np.stack([occlusion_mask(height_px, width_px, config, rng) for _ in range(batch)])
    mask = torch.from_numpy(masks).to(image.device)[:, None]
    if config.occlusion_fill == "zero":
        fill = torch.zeros((), dtype=image.dtype, device=image.device)
    else:
        fill = image.mean(dim=(2, 3), keepdim=True)
    return torch.where(mask, fill, image)


def sparsify_points(
    points: torch.Tensor, point_valid: torch.Tensor, keep_fraction: float, rng: np.random.Generator
) -> tuple[torch.Tensor, torch.Tensor]:
    """Sparse-PointCloud: keep round(keep_fraction * n) of each frame's n valid points.

    The kept points are a uniform draw without replacement; dropped points become
    padding (point_valid False, all fields 0, as the collate pads), so a consumer that
    ignored the mask would still not see them.
    """
    valid_np = point_valid.detach().cpu().numpy()
    keep_np = np.zeros_like(valid_np)
    for b in range(len(valid_np)):
        index = np.flatnonzero(valid_np[b])
        n_keep = int(round(keep_fraction * len(index)))
        keep_np[b, index[rng.permutation(len(index))[:n_keep]]] = True
    keep = torch.from_numpy(keep_np).to(point_valid.device)
    return torch.where(keep[..., None], points, torch.zeros((), dtype=points.dtype, device=points.device)), keep


def add_noise(
    image: torch.Tensor | None,
    points: torch.Tensor,
    point_valid: torch.Tensor,
    image_sigma: float,
    point_sigma_m: float,
    rng: np.random.Generator,
) -> tuple[torch.Tensor | None, torch.Tensor]:
    """Noisy-Inputs: N(0, image_sigma) on pixels in [0, 1] (then clipped to [0, 1]) and
    N(0, point_sigma_m) on x, y, z of valid points; colours and padding stay as they were.
    """
    image_noise = None if image is None else np.zeros(tuple(image.shape), dtype=np.float32)
    valid_np = point_valid.detach().cpu().numpy()
    point_noise = np.zeros((*valid_np.shape, 3), dtype=np.float32)
    for b in range(len(valid_np)):
        if image_noise is not None:
            image_noise[b] = rng.normal(0.0, image_sigma, size=image_noise.shape[1:])
        index = np.flatnonzero(valid_np[b])
        point_noise[b, index] = rng.normal(0.0, point_sigma_m, size=(len(index), 3))
    noisy_points = points.clone()
    noisy_points[..., :3] += torch.from_numpy(point_noise).to(points.device, points.dtype)
    if image is None:
        return None, noisy_points
    noisy_image = (image + torch.from_numpy(image_noise).to(image.device, image.dtype)).clamp(0.0, 1.0)
    return noisy_image, noisy_points


def apply_corruption(
    name: str,
    points: torch.Tensor,
    point_valid: torch.Tensor,
    image: torch.Tensor | None,
    rng: np.random.Generator,
    config: Corruption,
) -> ModelInputs:
    """The inputs of one test-time row (`CORRUPTIONS`) from the clean batch tensors."""
    if name == "occluded_image":
        if image is None:
            raise ValueError("occluded_image needs the image")
        return ModelInputs(points, point_valid, occlude_image(image, config, rng), True)
    if name == "sparse_pointcloud":
        sparse_points, sparse_valid = sparsify_points(points, point_valid, config.sparse_keep_fraction, rng)
        return ModelInputs(sparse_points, sparse_valid, image, False)
    if name == "noisy_inputs":
        noisy_image, noisy_points = add_noise(
            image, points, point_valid, config.image_noise_sigma, config.point_noise_sigma_m, rng
        )
        return ModelInputs(noisy_points, point_valid, noisy_image, image is not None)
    raise ValueError(f"unknown corruption {name!r}; expected one of {CORRUPTIONS}")
