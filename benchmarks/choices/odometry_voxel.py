"""Evidence for odometry.voxel_size_m, on training routes only.

    .venv/bin/python benchmarks/choices/odometry_voxel.py [--per-terrain 3] [--voxels 0.4 0.6 0.8]

Needs simulated bags (data/bags) for the default experiment. Runs KISS-ICP on the first
--per-terrain training bags of each terrain for each voxel size and scores it against
the bags' ground truth (ATE, final drift) and ms per scan; compare the ms ratios within
one run (the machine is noisy). Writes reports/benchmarks/odometry_voxel.json.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import logging
import time
from pathlib import Path

import numpy as np
from hydra.utils import instantiate

from marstrav.config import compose
from marstrav.config_types import to_typed
from marstrav.io.manifest import read_manifest
from marstrav.layout import Layout
from marstrav.odometry import OdometryConfig, trajectory_metrics
from marstrav.odometry.kiss import ground_truth_trajectory, kiss_icp_trajectory


def training_bags(cfg, per_terrain: int) -> list[Path]:
    out, layout = [], Layout.from_paths(cfg.paths)
    for terrain in cfg.terrains:
        ok = [s for s in read_manifest(layout.manifest(terrain)).ok_segments() if s.split == "train"]
        out += [layout.bag(terrain, s.bag) for s in ok[:per_terrain]]
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--per-terrain", type=int, default=3)
    parser.add_argument("--voxels", type=float, nargs="+", default=[0.4, 0.6, 0.8])
    args = parser.parse_args()
    logging.disable(logging.INFO)
    cfg = compose()
    topics = instantiate(cfg.topics)
    base = to_typed(cfg.odometry, OdometryConfig, "odometry")
    bags = training_bags(cfg, args.per_terrain)
    result = {"bags": [str(b) for b in bags], "voxels": {}}
    for voxel in args.voxels:
        config = dataclasses.replace(base, voxel_size_m=voxel)
        seconds, scans, ate, drift = 0.0, 0, [], []
        for bag in bags:
            started = time.perf_counter()
            estimate = kiss_icp_trajectory(bag, topics, config)
            seconds += time.perf_counter() - started
            scans += len(estimate.stamp_ns)
            metrics = trajectory_metrics(estimate, ground_truth_trajectory(bag, topics, config), config.metrics)
            ate.append(metrics.ate_rmse_m)
            drift.append(metrics.final_drift_pct if metrics.final_drift_pct is not None else np.nan)
        row = {
            "ms_per_scan": round(1e3 * seconds / scans, 1),
            "ate_rmse_m": round(float(np.mean(ate)), 3),
            "final_drift_pct_mean": round(float(np.nanmean(drift)), 2),
            "final_drift_pct_max": round(float(np.nanmax(drift)), 2),
        }
        result["voxels"][str(voxel)] = row
        print(f"voxel {voxel} m: {row}")
    out = Layout.from_paths(cfg.paths).benchmark("odometry_voxel.json")
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(result, indent=2) + "\n")


if __name__ == "__main__":
    main()
