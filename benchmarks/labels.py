"""Label speed on synthetic data: TC throughput, BGK interpolation, BEV crops.

    .venv/bin/python benchmarks/labels.py [--samples 1000000] [--repeats 3]

Prints the figures and writes reports/benchmarks/labels.json. Synthetic stream: a
200 Hz IMU on a rover looping at 0.3 m/s through a 36 m x 36 m area (so cells get
revisited, as on real routes), with position-dependent "terrain" signals plus noise.
Each timing is the best of --repeats runs.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import tempfile
import time
from pathlib import Path

import numpy as np

from marstrav.labels.bev import bev_label
from marstrav.labels.bgk import interpolate_tc_grid
from marstrav.labels.tc import cell_costs
from marstrav.testing.config import typed_config

ROOT = Path(__file__).resolve().parents[1]
IMU_RATE_HZ = 200.0
SPEED_MPS = 0.3


def synthetic_stream(n: int, seed: int = 0):
    """(stamps_s, positions_m, accel_mps2, gyro_radps) of a looping drive."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) / IMU_RATE_HZ
    # Lissajous loop of about 18 m amplitude; s is arc-length-like so the speed is ~0.3 m/s.
    s = SPEED_MPS * t / 18.0
    x = 18.0 * np.sin(s)
    y = 18.0 * np.sin(1.37 * s + 0.5)
    z = 0.3 * np.sin(0.7 * x) * np.cos(0.5 * y)
    p = np.stack([x, y, z], axis=1)
    bump = np.sin(3.0 * x) * np.cos(2.0 * y)
    a = np.stack([0.2 * bump, 0.1 * np.cos(4.0 * x), 3.72 + 0.5 * bump], 1) + rng.normal(0.0, 0.05, (n, 3))
    w = np.stack([0.3 * np.cos(2.0 * x), 0.2 * bump, 0.05 * np.ones(n)], 1) + rng.normal(0.0, 0.01, (n, 3))
    return t, p, a, w


def best_time(fn, repeats: int):
    best, result = np.inf, None
    for _ in range(repeats):
        start = time.perf_counter()
        result = fn()
        best = min(best, time.perf_counter() - start)
    return best, result


def bench_tc(stream, repeats):
    out = {}
    n = len(stream[0])
    for domain in ("spatial", "time"):
        cfg = typed_config("labels", domain=domain)
        seconds, cells = best_time(lambda: cell_costs(*stream, cfg), repeats)
        out[domain] = {"seconds": seconds, "samples_per_s": n / seconds, "cells": len(cells)}
    return out


def bench_bgk(cells, resolution_m, repeats):
    cfg = typed_config("labels.bgk", resolution_m=resolution_m)
    seconds, tc_map = best_time(
        lambda: interpolate_tc_grid(cells.ix, cells.iy, cells.tc_raw, cells.cell_size_m, cfg), repeats
    )
    nodes = int(np.prod(tc_map.geometry.shape))
    labelled = int(tc_map.mask.sum())
    return {
        "resolution_m": resolution_m,
        "seconds": seconds,
        "grid_shape": list(tc_map.geometry.shape),
        "output_cells": nodes,
        "output_cells_per_s": nodes / seconds,
        "labelled_cells": labelled,
        "labelled_cells_per_s": labelled / seconds,
        "input_cells": len(cells),
    }, tc_map


def bench_bev(tc_map, stream, repeats, n_frames=200):
    grid = typed_config("bev")
    t, p = stream[0], stream[1]
    idx = np.linspace(1, len(t) - 1, n_frames).astype(int)
    yaw = np.arctan2(p[idx, 1] - p[idx - 1, 1], p[idx, 0] - p[idx - 1, 0])
    poses = np.stack([p[idx, 0], p[idx, 1], yaw], axis=1)
    out = {}
    for sampling in ("nearest", "bilinear"):
        seconds, _ = best_time(lambda: [bev_label(tc_map, pose, grid, sampling) for pose in poses], repeats)
        out[sampling] = {"frames_per_s": n_frames / seconds, "bev_shape": list(grid.shape)}
    return out


def write_json(path: Path, data: dict) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=path.name + ".", suffix=".tmp", dir=path.parent)
    with os.fdopen(fd, "w") as f:
        json.dump(data, f, indent=2)
        f.write("\n")
    os.replace(tmp, path)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--samples", type=int, default=1_000_000)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--out", type=Path, default=ROOT / "reports" / "benchmarks" / "labels.json")
    args = parser.parse_args()

    stream = synthetic_stream(args.samples)
    tc = bench_tc(stream, args.repeats)
    for domain, r in tc.items():
        print(
            f"TC ({domain}): {r['samples_per_s']:,.0f} IMU samples/s ({args.samples:,} samples -> {r['cells']:,} cells in {r['seconds']:.3f} s)"
        )
    cells = cell_costs(*stream, typed_config("labels"))
    bgk, maps = [], {}
    for resolution_m in (0.05, 0.01):  # default, paper
        r, maps[resolution_m] = bench_bgk(cells, resolution_m, args.repeats)
        bgk.append(r)
        print(
            f"BGK at {resolution_m} m: {r['output_cells_per_s']:,.0f} output cells/s "
            f"({r['labelled_cells_per_s']:,.0f} labelled/s; {r['input_cells']:,} cells -> grid {r['grid_shape']} in {r['seconds']:.3f} s)"
        )
    bev = bench_bev(maps[0.05], stream, args.repeats)
    for sampling, r in bev.items():
        print(f"BEV crop ({sampling}, 0.05 m map -> {r['bev_shape']}): {r['frames_per_s']:,.0f} frames/s")
    del maps

    write_json(
        args.out,
        {
            "machine": {"cpus": os.cpu_count(), "python": platform.python_version(), "numpy": np.__version__},
            "synthetic": {
                "samples": args.samples,
                "imu_rate_hz": IMU_RATE_HZ,
                "speed_mps": SPEED_MPS,
                "repeats": args.repeats,
            },
            "tc": tc,
            "bgk": bgk,
            "bev_crop": bev,
        },
    )
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
