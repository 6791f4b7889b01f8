"""Training augmentation (paper, "Training and Optimization"): rotation, translation, noise.

A random rigid motion of the ego frame, yaw about base_link's z and a shift in x, y,
moves the points and the BEV label together: p' = R(yaw) p + t. The label is
resampled on the same grid with nearest lookup, label'(c) = label(R(-yaw) (c - t));
cells whose source lies outside the grid become unlabelled (mask False). The image is
not warped (a camera view has no BEV rotation); it only gets pixel noise, and a noised
image is flagged so its embedding is computed afresh, never taken from the cache.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from marstrav.configs.data import AugmentConfig  # noqa: F401 - train.augment, re-exported
from marstrav.labels.bev import BevGrid


@dataclass(frozen=True)
class AugmentedFrame:
    points: np.ndarray  # (n, C) float32, x, y, z first
    image: np.ndarray  # (H, W, 3) float32 in [0, 1]
    label: np.ndarray  # (nx, ny) float32
    mask: np.ndarray  # (nx, ny) bool
    image_augmented: bool


def move_points(points: np.ndarray, yaw_rad: float, translation_m: np.ndarray) -> np.ndarray:
    """p' = R(yaw) p + t on the x, y columns; z and the other columns unchanged."""
    moved = np.array(points, dtype=np.float32, copy=True)
    c, s = math.cos(yaw_rad), math.sin(yaw_rad)
    x, y = points[:, 0].astype(np.float64), points[:, 1].astype(np.float64)
    moved[:, 0] = c * x - s * y + translation_m[0]
    moved[:, 1] = s * x + c * y + translation_m[1]
    return moved


def move_bev(
    label: np.ndarray, mask: np.ndarray, grid: BevGrid, yaw_rad: float, translation_m: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """The label and mask after the motion, nearest-resampled on the same grid."""
    cx, cy = np.meshgrid(grid.centres_x_m(), grid.centres_y_m(), indexing="ij")
    c, s = math.cos(yaw_rad), math.sin(yaw_rad)
    dx, dy = cx - translation_m[0], cy - translation_m[1]
    source_x, source_y = c * dx + s * dy, -s * dx + c * dy  # R(-yaw) (c - t)
    i, j = grid.cell_index(source_x, source_y)
    nx, ny = grid.shape
    inside = (i >= 0) & (i < nx) & (j >= 0) & (j < ny)
    i, j = np.clip(i, 0, nx - 1), np.clip(j, 0, ny - 1)
    moved_mask = inside & mask[i, j]
    moved_label = np.where(moved_mask, label[i, j], 0.0).astype(np.float32)
    return moved_label, moved_mask


def augment_frame(
    points: np.ndarray,
    image: np.ndarray,
    label: np.ndarray,
    mask: np.ndarray,
    grid: BevGrid,
    config: AugmentConfig,
    rng: np.random.Generator,
) -> AugmentedFrame:
    """One random augmentation of a frame; `image` is float in [0, 1].

    Draws happen in a fixed order (yaw, shift, point noise, image choice, image noise),
    so the same generator state gives the same frame.
    """
    yaw_rad = math.radians(rng.uniform(-config.rotation_max_deg, config.rotation_max_deg))
    shift_m = rng.uniform(-config.translation_max_m, config.translation_max_m, size=2)
    if yaw_rad != 0.0 or shift_m.any():
        points = move_points(points, yaw_rad, shift_m)
        label, mask = move_bev(label, mask, grid, yaw_rad, shift_m)
    if config.point_noise_std_m > 0:
        points = np.array(points, dtype=np.float32, copy=True)
        points[:, :3] += rng.normal(0.0, config.point_noise_std_m, size=(len(points), 3)).astype(np.float32)
    noisy = config.image_noise_std > 0 and rng.uniform() < config.image_noise_prob
    if noisy:
        noise = rng.normal(0.0, config.image_noise_std, size=image.shape).astype(np.float32)
        image = np.clip(image + noise, 0.0, 1.0)
    return AugmentedFrame(points, image, label, mask, bool(noisy))
