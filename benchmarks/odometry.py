"""KISS-ICP speed (and accuracy) on a synthetic bag with known ground truth.

    .venv/bin/python benchmarks/odometry.py [--duration-s 8] [--repeats 3]

Builds a bag with marstrav.testing.lidar_bag (a boulder-and-pole field, a 0.5 m/s
arc, a MID-360-like scan of 720 x 32 rays per 0.1 s sweep, 1 cm range noise), then
times, for each config: KISS-ICP's register_frame alone on scans already in memory
(ms/frame), and the whole kiss_icp_trajectory (bag reading, KISS-ICP, gravity
alignment). Prints the figures and writes reports/benchmarks/odometry.json with the
ATE and drift of the same runs. Each timing is the best of --repeats runs.
"""

from __future__ import annotations

import argparse
import os
import platform
import tempfile
import time
from pathlib import Path

import numpy as np

from marstrav.io.bags import TOPICS, iter_pointclouds
from marstrav.io.files import write_json
from marstrav.odometry import (
    OdometryConfig,
    ground_truth_trajectory,
    kiss_icp_trajectory,
    trajectory_metrics,
)
from marstrav.odometry.kiss import kiss_config, point_times_s
from marstrav.testing.config import typed_config
from marstrav.testing.lidar_bag import Drive, LidarPattern, write_synthetic_bag

ROOT = Path(__file__).resolve().parents[1]
PATTERN = LidarPattern(n_azimuth=720, n_elevation=32, range_noise_m=0.01)


def configs() -> dict[str, OdometryConfig]:
    default = typed_config("odometry")
    return {
        "default (max_range 40 m, voxel 0.4 m)": default,
        "scene range (max_range 20 m, voxel 0.2 m)": typed_config("odometry", max_range_m=20.0),
    }


def best_time(fn, repeats: int):
    best, result = np.inf, None
    for _ in range(repeats):
        start = time.perf_counter()
        result = fn()
        best = min(best, time.perf_counter() - start)
    return best, result


def register_all(scans, config: OdometryConfig) -> None:
    from kiss_icp.kiss_icp import KissICP

    odometry = KissICP(kiss_config(config))
    for points, times in scans:
        odometry.register_frame(points, times)


def bench_config(bag: Path, scans, config: OdometryConfig, repeats: int) -> dict:
    n = len(scans)
    register_s, _ = best_time(lambda: register_all(scans, config), repeats)
    total_s, poses = best_time(lambda: kiss_icp_trajectory(bag, TOPICS, config), repeats)
    metrics = trajectory_metrics(
        poses, ground_truth_trajectory(bag, TOPICS, config), typed_config("odometry.metrics", segment_length_m=2.0)
    )
    return {
        "max_range_m": config.max_range_m,
        "voxel_size_m": kiss_config(config).mapping.voxel_size,
        "register_ms_per_frame": 1000 * register_s / n,
        "trajectory_ms_per_frame": 1000 * total_s / n,
        "metrics": metrics.to_dict(),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration-s", type=float, default=8.0)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--out", type=Path, default=ROOT / "reports" / "benchmarks" / "odometry.json")
    args = parser.parse_args()

    drive = Drive(duration_s=args.duration_s)
    with tempfile.TemporaryDirectory() as tmp:
        start = time.perf_counter()
        bag = write_synthetic_bag(Path(tmp) / "bench", drive, pattern=PATTERN)
        build_s = time.perf_counter() - start
        scans = [(c.xyz.astype(np.float64), point_times_s(c)) for c in iter_pointclouds(bag, TOPICS.lidar)]
        points = float(np.mean([len(p) for p, _ in scans]))
        print(f"synthetic bag: {len(scans)} scans, {points:,.0f} points/scan, built in {build_s:.1f} s")
        results = {}
        for name, config in configs().items():
            r = results[name] = bench_config(bag, scans, config, args.repeats)
            m = r["metrics"]
            print(
                f"{name}: KISS-ICP {r['register_ms_per_frame']:.1f} ms/frame "
                f"(whole trajectory from the bag {r['trajectory_ms_per_frame']:.1f} ms/frame); "
                f"ATE {100 * m['ate_rmse_m']:.1f} cm, drift {m['final_drift_pct']:.2f} % of {m['distance_m']:.2f} m"
            )

    write_json(
        args.out,
        {
            "machine": {"cpus": os.cpu_count(), "python": platform.python_version(), "numpy": np.__version__},
            "synthetic": {
                "scans": len(scans),
                "points_per_scan": points,
                "rays_per_scan": PATTERN.n_azimuth * PATTERN.n_elevation,
                "range_noise_m": PATTERN.range_noise_m,
                "speed_mps": drive.speed_mps,
                "yaw_rate_radps": drive.yaw_rate_radps,
                "duration_s": drive.duration_s,
                "repeats": args.repeats,
            },
            "configs": results,
        },
    )
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
