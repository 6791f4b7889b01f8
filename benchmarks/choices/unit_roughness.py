"""Evidence for conf/terrain/roughness: how much each unit's micro-relief raises the IMU cost.

    .venv/bin/python benchmarks/choices/unit_roughness.py [--speeds 0.3 0.6 0.9] [--rms-cm 0 1 2 3]

The default rover drives straight along a flat strip made of 6 m sections, one per
micro-relief RMS height (Gaussian-correlated at `--correlation-m`, as UnitRoughness
makes it), and the paper's TC terms are computed per 0.2 m cell from the simulated IMU
with ground-truth positions. Synthetic ground only: no training or test route is used.
Prints and writes reports/benchmarks/unit_roughness.json (per speed and RMS: mean and
std over cells of the jerk RMS, acceleration RMS and theta_cum).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
from pathlib import Path

import mujoco
import numpy as np
from scipy import ndimage

from marstrav.labels.tc import cell_costs
from marstrav.sim.rover import PurePursuit, RoverConfig, build_rover_world
from marstrav.sim.sensors import Imu, SensorsConfig
from marstrav.sim.world import WorldConfig
from marstrav.testing.config import typed_config
from marstrav.testing.terrain import terrain_from_elevation

RES_M, SECTION_M, LEAD_M, WIDTH_M = 0.05, 6.0, 3.0, 6.0


def strip(rms_m: list[float], correlation_m: float, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Elevation of the strip and the x (m) of each cell column."""
    length = SECTION_M * len(rms_m) + 2 * LEAD_M
    rows, cols = int(WIDTH_M / RES_M), int(length / RES_M)
    noise = ndimage.gaussian_filter(np.random.default_rng(seed).standard_normal((rows, cols)), correlation_m / RES_M)
    noise /= noise.std()
    x = (np.arange(cols) + 0.5 - cols / 2) * RES_M
    z = np.zeros((rows, cols))
    for k, rms in enumerate(rms_m):
        lo = -length / 2 + LEAD_M + k * SECTION_M
        section = (x >= lo) & (x < lo + SECTION_M)
        z[:, section] = rms * noise[:, section]
    return z, x


def drive(z: np.ndarray, speed_mps: float) -> tuple[np.ndarray, ...]:
    """IMU stamps, base positions, specific force and rate of one straight drive."""
    length = z.shape[1] * RES_M
    world, rover = build_rover_world(
        terrain_from_elevation("strip", z.astype(np.float32), RES_M), WorldConfig(), RoverConfig(), SensorsConfig()
    )
    data = mujoco.MjData(world.model)
    start, end = -length / 2 + 1.5, length / 2 - 1.5
    rover.place(data, start, 0.0, 0.0)
    follower = PurePursuit(
        np.array([[start, 0.0], [end, 0.0]]), dataclasses.replace(RoverConfig().controller, speed_mps=speed_mps)
    )
    imu = Imu(world, SensorsConfig().imu, np.random.default_rng(0))
    every = int(round(1.0 / SensorsConfig().imu.rate_hz / world.model.opt.timestep))
    t, p, a, w = [], [], [], []
    for step in range(1, int(2.0 * length / speed_mps / world.model.opt.timestep)):
        command = follower.command(*rover.pose_xy_yaw(data))
        rover.drive(data, command.speed_mps, command.yaw_rate_rps)
        mujoco.mj_step(world.model, data)
        if step % every == 0:
            sample = imu.sample(data)
            t.append(data.time), p.append(data.xpos[rover.body_id].copy())
            a.append(sample.specific_force_mps2), w.append(sample.angular_rate_rps)
        if command.done:
            break
    return tuple(map(np.asarray, (t, p, a, w)))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--speeds", type=float, nargs="+", default=[0.3, 0.6, 0.9])
    parser.add_argument("--rms-cm", type=float, nargs="+", default=[0.0, 0.4, 1.5])
    parser.add_argument("--correlation-m", type=float, default=0.025)
    parser.add_argument("--out", type=Path, default=Path("reports/benchmarks/unit_roughness.json"))
    args = parser.parse_args()
    rms_m = [v / 100 for v in args.rms_cm]
    z, _ = strip(rms_m, args.correlation_m)
    length = z.shape[1] * RES_M
    rows = []
    for speed in args.speeds:
        cells = cell_costs(*drive(z, speed), typed_config("labels"))
        for k, rms in enumerate(rms_m):
            lo = -length / 2 + LEAD_M + k * SECTION_M
            inner = (cells.x_m >= lo + 1.0) & (cells.x_m < lo + SECTION_M - 0.5)  # past the section's edges
            row = {"speed_mps": speed, "rms_m": rms, "n_cells": int(inner.sum())}
            for name in ("jerk_rms", "accel_rms_mps2", "angular_radps"):
                values = getattr(cells, name)[inner]
                row[f"{name}_mean"], row[f"{name}_std"] = float(values.mean()), float(values.std())
            rows.append(row)
            print(
                f"{speed:.1f} m/s, {rms * 100:.1f} cm RMS: jerk RMS {row['jerk_rms_mean']:7.1f} "
                f"(sd {row['jerk_rms_std']:6.1f}), accel RMS {row['accel_rms_mps2_mean']:.3f}, "
                f"theta_cum {row['angular_radps_mean']:.3f}  [{row['n_cells']} cells]"
            )
    args.out.parent.mkdir(parents=True, exist_ok=True)
    tmp = args.out.with_suffix(".json.tmp")
    tmp.write_text(json.dumps({"correlation_m": args.correlation_m, "rows": rows}, indent=2) + "\n")
    tmp.replace(args.out)


if __name__ == "__main__":
    main()
