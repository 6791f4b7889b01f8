"""What the simulated sensors see: one camera frame and one LiDAR scan, read back
from a recorded bag (so the figure shows what later stages get)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from marstrav.figures import pyplot, save_png
from marstrav.io.bags import Topics, iter_images, iter_pointclouds


def save_sensor_figure(bag: Path, topics: Topics, path: Path, title: str) -> Path:
    """Middle camera frame beside the middle LiDAR scan (top view, coloured by height)."""
    plt = pyplot()

    images = list(iter_images(bag, topics.camera))
    clouds = list(iter_pointclouds(bag, topics.lidar))
    frame, cloud = images[len(images) // 2], clouds[len(clouds) // 2]
    fig, axes = plt.subplots(1, 2, figsize=(13, 5), constrained_layout=True)
    axes[0].imshow(frame.rgb)
    axes[0].set_title(f"camera {frame.frame_id}, {frame.rgb.shape[1]}x{frame.rgb.shape[0]}")
    axes[0].axis("off")
    xyz = cloud.xyz
    shown = axes[1].scatter(xyz[:, 0], xyz[:, 1], c=xyz[:, 2], s=1, cmap="viridis")
    axes[1].set_aspect("equal")
    axes[1].set_xlim(-12, 20)
    axes[1].set_ylim(-16, 16)
    axes[1].set_xlabel(f"x [m] ({cloud.frame_id})")
    axes[1].set_ylabel("y [m]")
    axes[1].set_title(f"LiDAR scan: {len(xyz)} points, sweep {np.ptp(cloud.time_offset_s) * 1e3:.0f} ms")
    fig.colorbar(shown, ax=axes[1], label="z [m] in the sensor frame")
    fig.suptitle(title)
    return save_png(fig, path, dpi=100)
