"""Evidence for labels.pose_smoothing.bandwidth_s, on training routes only.

    .venv/bin/python benchmarks/choices/pose_smoothing.py [--bandwidths 0 0.5 1 2 3 5]

Needs the odometry stage's output (data/odometry) for the default experiment. For each
bandwidth: positions at 200 Hz from the KISS-ICP poses through the smoothing spline,
compared with the ground-truth positions at the same stamps: mean |Delta s error| per
sample and path length / true path length. Writes reports/benchmarks/pose_smoothing.json.
"""

from __future__ import annotations

import argparse
import json

import numpy as np

from marstrav.config import compose
from marstrav.io.manifest import read_manifest
from marstrav.layout import Layout
from marstrav.odometry.smoothing import positions_at
from marstrav.odometry.stored import stored_poses

IMU_PERIOD_NS = 5_000_000


def training_routes(cfg) -> list[tuple[str, str]]:
    out, layout = [], Layout.from_paths(cfg.paths)
    for terrain in cfg.terrains:
        out += [
            (terrain, s.route_id) for s in read_manifest(layout.manifest(terrain)).ok_segments() if s.split == "train"
        ]
    return out


def step_errors(cfg, terrain: str, route: str, bandwidths) -> dict:
    estimate = stored_poses(cfg, terrain, route, "kiss_icp")
    truth = stored_poses(cfg, terrain, route, "ground_truth")
    at = np.arange(
        max(estimate.stamp_ns[0], truth.stamp_ns[0]),
        min(estimate.stamp_ns[-1], truth.stamp_ns[-1]),
        IMU_PERIOD_NS,
        dtype=np.int64,
    )
    ds_true = np.linalg.norm(np.diff(positions_at(truth, at), axis=0), axis=1)
    out = {}
    for bandwidth in bandwidths:
        ds = np.linalg.norm(np.diff(positions_at(estimate, at, bandwidth), axis=0), axis=1)
        out[bandwidth] = (np.abs(ds - ds_true), ds.sum() / ds_true.sum())
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--bandwidths", type=float, nargs="+", default=[0.0, 0.5, 1.0, 2.0, 3.0, 5.0])
    args = parser.parse_args()
    cfg = compose()
    routes = training_routes(cfg)
    per_route = [step_errors(cfg, t, r, args.bandwidths) for t, r in routes]
    result = {"routes": len(routes), "bandwidths": {}}
    for bandwidth in args.bandwidths:
        errors = np.concatenate([r[bandwidth][0] for r in per_route])
        ratio = float(np.mean([r[bandwidth][1] for r in per_route]))
        result["bandwidths"][str(bandwidth)] = {
            "step_error_mm": round(1e3 * float(errors.mean()), 3),
            "path_length_ratio": round(ratio, 3),
        }
        print(
            f"bandwidth {bandwidth:4.2f} s: |ds error| {1e3 * errors.mean():.3f} mm per sample, "
            f"path / true {ratio:.3f}  ({len(routes)} training routes)"
        )
    out = Layout.from_paths(cfg.paths).benchmark("pose_smoothing.json")
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(result, indent=2) + "\n")


if __name__ == "__main__":
    main()
