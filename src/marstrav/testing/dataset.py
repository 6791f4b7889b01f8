"""A small sharded dataset whose label is a deterministic function of the geometry, written
by the dataset's own `ShardWriter`: what the training and evaluation tests learn from."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from marstrav.bev_grid import BevGrid
from marstrav.data.shards import FrameMeta, ShardWriter, index_grid

# A 4 m x 4 m grid at 0.2 m (20 x 20 cells) centred on base_link: small enough for tests.
SYNTHETIC_GRID = {"x_min_m": -2.0, "x_max_m": 2.0, "y_min_m": -2.0, "y_max_m": 2.0, "cell_size_m": 0.2}
_MARS_RGB = np.array([0.72, 0.45, 0.30])
_VARIATION_WINDOW_CELLS = 7


def make_synthetic_dataset(
    folder: str | Path,
    n_frames: int = 24,
    grid: Mapping[str, float] | None = None,
    image_hw: Sequence[int] = (32, 32),
    seed: int = 0,
    frames_per_shard: int = 8,
    points_per_frame: int = 1500,
    split_fractions: Sequence[float] = (0.6, 0.2, 0.2),
    step_m: float = 0.3,
) -> Path:
    """Writes a small dataset whose label is a deterministic function of the geometry.

    Every frame is a field of Gaussian mounds h(x, y) (0.05-0.5 m high, sigma 0.4-1.0 m)
    sampled by `points_per_frame` points. A cell's label is
    ``clip((max - min of h over its 7 x 7 neighbourhood of cell centres) / step_m, 0, 1)``,
    a local height variation the network can read from the points, on a scale (1.4 m
    at 0.2 m cells) that its stride-4 features resolve. The mask is a
    corridor along x (a driven strip), so some cells stay unlabelled. Splits are
    contiguous blocks of frames in `split_fractions` proportions (train, val, test).
    """
    grid = dict(grid or SYNTHETIC_GRID)
    bev = index_grid(grid)
    rng = np.random.default_rng(seed)
    splits = _split_names(n_frames, split_fractions)
    with ShardWriter(
        folder,
        grid,
        image_hw,
        None,
        frames_per_shard,
        metadata={"generator": "make_synthetic_dataset", "seed": seed, "step_m": step_m},
    ) as writer:
        for k in range(n_frames):
            arrays = _synthetic_frame(rng, bev, tuple(image_hw), points_per_frame, step_m)
            meta = FrameMeta(
                frame_id=f"synthetic_{k:05d}",
                split=splits[k],
                terrain="synthetic",
                route_id=f"route_{k // 4:03d}",
                base_route_id=f"route_{k // 4:03d}",
                speed_mps=(0.2, 0.4, 0.6)[k % 3],
                bag="synthetic",
                stamp_ns=k * 100_000_000,
            )
            writer.append(meta, *arrays)
    return Path(folder)


def _split_names(n_frames: int, fractions: Sequence[float]) -> list[str]:
    n_train = int(round(n_frames * fractions[0]))
    n_val = int(round(n_frames * fractions[1]))
    return ["train"] * n_train + ["val"] * n_val + ["test"] * (n_frames - n_train - n_val)


def _synthetic_frame(
    rng: np.random.Generator, bev: BevGrid, image_hw: tuple[int, int], n_points: int, step_m: float
) -> tuple[np.ndarray, ...]:
    from scipy import ndimage

    n_bumps = int(rng.integers(2, 7))
    centres = np.stack(
        [
            rng.uniform(bev.x_min_m - 0.5, bev.x_max_m + 0.5, n_bumps),
            rng.uniform(bev.y_min_m - 0.5, bev.y_max_m + 0.5, n_bumps),
        ],
        axis=1,
    )
    heights_m = rng.uniform(0.05, 0.5, n_bumps) * rng.uniform(0.1, 1.0)  # terrains differ in roughness
    widths_m = rng.uniform(0.4, 1.0, n_bumps)

    def height_m(x, y):
        d2 = (x[..., None] - centres[:, 0]) ** 2 + (y[..., None] - centres[:, 1]) ** 2
        return (heights_m * np.exp(-d2 / (2 * widths_m**2))).sum(axis=-1)

    def colour(h):
        return np.clip(_MARS_RGB * (0.6 + 0.4 * np.clip(h / 0.5, 0, 1))[..., None], 0, 1)

    x = rng.uniform(bev.x_min_m, bev.x_max_m, n_points)
    y = rng.uniform(bev.y_min_m, bev.y_max_m, n_points)
    h = height_m(x, y)
    z = h + rng.normal(0.0, 0.005, n_points)
    in_camera = x >= bev.x_min_m + 0.25 * (bev.x_max_m - bev.x_min_m)
    rgb = colour(h) * in_camera[:, None]
    points = np.column_stack([x, y, z, rgb, in_camera.astype(np.float64)]).astype(np.float32)

    cx, cy = np.meshgrid(bev.centres_x_m(), bev.centres_y_m(), indexing="ij")
    cell_h = height_m(cx, cy)
    window = _VARIATION_WINDOW_CELLS
    variation = ndimage.maximum_filter(cell_h, window, mode="nearest") - ndimage.minimum_filter(
        cell_h, window, mode="nearest"
    )
    label = np.clip(variation / step_m, 0.0, 1.0).astype(np.float32)
    corridor_y = rng.uniform(-0.25, 0.25) * (bev.y_max_m - bev.y_min_m)
    half_width_m = rng.uniform(0.2, 0.4) * (bev.y_max_m - bev.y_min_m)
    mask = np.abs(cy - corridor_y) < half_width_m

    # The image: the field seen from above, far (x_max) at the top, left (y_max) on the left.
    rows, cols = image_hw
    ix = bev.x_max_m - (np.arange(rows) + 0.5) * (bev.x_max_m - bev.x_min_m) / rows
    iy = bev.y_max_m - (np.arange(cols) + 0.5) * (bev.y_max_m - bev.y_min_m) / cols
    gx, gy = np.meshgrid(ix, iy, indexing="ij")
    image = np.round(colour(height_m(gx, gy)) * 255).astype(np.uint8)

    yaw = rng.uniform(-np.pi, np.pi)
    pose = np.array([*rng.uniform(0, 100, 2), 0.0, 0.0, 0.0, np.sin(yaw / 2), np.cos(yaw / 2)])
    return points, image, label, mask, pose
