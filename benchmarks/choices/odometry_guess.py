"""Evidence for odometry.initial_guess and odometry.deskew, on training routes only.

    .venv/bin/python benchmarks/choices/odometry_guess.py [--per-terrain 12]

Needs simulated bags (data/bags) for the default experiment. Runs KISS-ICP on the first
--per-terrain training bags of each terrain with KISS-ICP's constant-velocity guess or
the last pose as the ICP's start, with and without deskewing, and scores each against
the bags' ground truth. Writes reports/benchmarks/odometry_guess.json.
"""

from __future__ import annotations

import argparse
import dataclasses
import logging

import numpy as np
from hydra.utils import instantiate
from odometry_voxel import training_bags

from marstrav.config import compose
from marstrav.config_types import to_typed
from marstrav.io.files import write_json
from marstrav.layout import Layout
from marstrav.odometry import OdometryConfig, trajectory_metrics
from marstrav.odometry.kiss import ground_truth_trajectory, kiss_icp_trajectory

SETTINGS = (("constant_velocity", True), ("last_pose", True), ("last_pose", False), ("gyro", False))


def scores(bags, topics, config: OdometryConfig) -> dict:
    ate, drift = [], []
    for bag in bags:
        metrics = trajectory_metrics(
            kiss_icp_trajectory(bag, topics, config), ground_truth_trajectory(bag, topics, config), config.metrics
        )
        ate.append(metrics.ate_rmse_m)
        drift.append(metrics.final_drift_pct if metrics.final_drift_pct is not None else np.nan)
    ate = np.array(ate)
    return {
        "ate_rmse_m_median": round(float(np.median(ate)), 3),
        "ate_rmse_m_mean": round(float(ate.mean()), 3),
        "ate_rmse_m_max": round(float(ate.max()), 3),
        "bags_over_0.5m": int((ate > 0.5).sum()),
        "final_drift_pct_mean": round(float(np.nanmean(drift)), 2),
        "bags": len(bags),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--per-terrain", type=int, default=12)
    parser.add_argument(
        "--settings",
        nargs="*",
        default=None,
        help="guess:deskew pairs to run, e.g. last_pose:off gyro:off (default: all)",
    )
    parser.add_argument("--out", default="odometry_guess.json", help="file name under reports/benchmarks/")
    args = parser.parse_args()
    logging.disable(logging.INFO)
    cfg = compose()
    topics = instantiate(cfg.topics)
    base = to_typed(cfg.odometry, OdometryConfig, "odometry")
    bags = training_bags(cfg, args.per_terrain)
    by_terrain = {terrain: [b for b in bags if b.parent.name == terrain] for terrain in cfg.terrains}
    result = {"per_terrain": args.per_terrain, "settings": {}}
    wanted = SETTINGS if not args.settings else [(g, d == "on") for g, d in (item.split(":") for item in args.settings)]
    for guess, deskew in wanted:
        config = dataclasses.replace(base, initial_guess=guess, deskew=deskew)
        name = f"{guess}, deskew {'on' if deskew else 'off'}"
        result["settings"][name] = {}
        for terrain, terrain_bags in by_terrain.items():
            result["settings"][name][terrain] = scores(terrain_bags, topics, config)
            print(f"{name} {terrain}: {result['settings'][name][terrain]}", flush=True)
    write_json(Layout.from_paths(cfg.paths).benchmark(args.out), result)


if __name__ == "__main__":
    main()
