"""Evidence for conf/rover's running gear: rigid, oscillating front axle (pivot) or sprung.

    .venv/bin/python benchmarks/choices/running_gear.py [--duration-s 20] [--speed-mps 0.6]

Each rover drives straight for `--duration-s` over synthetic ground (no training or test
route): flat; 1 cm of smooth relief (Gaussian-correlated at sigma 0.4 m); 4 cm of relief
with 1.5 cm of grit (sigma 0.05 m, bedrock's RMS). Per 5 ms it records how many wheels
touch the ground and the chassis' vertical acceleration. Prints, per ground and rover,
the share of time on four wheels, the mean number of wheels down, the acceleration's sd
and its strongest frequency (on flat ground: the heightfield's triangle edges, at
2 v / resolution), and writes reports/benchmarks/running_gear.json.
"""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path

import mujoco
import numpy as np
from scipy import ndimage

from marstrav.configs.sim import PivotConfig, SuspensionConfig
from marstrav.io.files import write_json
from marstrav.sim.rover import WHEELS, build_rover_world
from marstrav.testing.config import typed_config
from marstrav.testing.terrain import terrain_from_elevation

RES_M, SIZE_M, SAMPLE_S, WARMUP_S = 0.05, (10.0, 20.0), 0.005, 2.0


def ground(relief_m: float, grit_m: float, seed: int = 0) -> np.ndarray:
    """Elevation (rows, cols) at RES_M: smooth relief plus grit, each scaled to its RMS."""
    rng = np.random.default_rng(seed)
    shape = (int(SIZE_M[0] / RES_M), int(SIZE_M[1] / RES_M))
    z = np.zeros(shape)
    for rms_m, sigma_m in ((relief_m, 0.4), (grit_m, 0.05)):
        if rms_m > 0:
            layer = ndimage.gaussian_filter(rng.standard_normal(shape), sigma_m / RES_M)
            z += layer * rms_m / layer.std()
    return z.astype(np.float32)


def rovers() -> dict:
    rigid = dataclasses.replace(typed_config("rover"), pivot=PivotConfig(enabled=False))
    return {
        "rigid": rigid,
        "pivot": dataclasses.replace(rigid, pivot=PivotConfig(enabled=True)),
        "sprung": dataclasses.replace(rigid, suspension=SuspensionConfig(enabled=True)),
    }


def drive(elevation: np.ndarray, rover_cfg, speed_mps: float, duration_s: float) -> dict:
    terrain = terrain_from_elevation("ground", elevation, RES_M)
    world, rover = build_rover_world(terrain, typed_config("sim"), rover_cfg, typed_config("sensors"))
    model, data = world.model, mujoco.MjData(world.model)
    rover.place(data, -SIZE_M[1] / 2 + 2.0, 0.0, 0.0)
    wheels = {model.geom(f"wheel_{w}").id for w in WHEELS}
    every = max(1, int(round(SAMPLE_S / model.opt.timestep)))
    touching, accel_z = [], []
    for k in range(int(round(duration_s / model.opt.timestep))):
        rover.drive(data, speed_mps, 0.0)
        mujoco.mj_step(model, data)
        if k % every or k * model.opt.timestep < WARMUP_S:
            continue
        touching.append(len({g for c in data.contact[: data.ncon] for g in (c.geom1, c.geom2) if g in wheels}))
        acc = np.zeros(6)
        mujoco.mj_objectAcceleration(model, data, mujoco.mjtObj.mjOBJ_BODY, rover.body_id, acc, 1)
        accel_z.append(acc[5])
    touching, accel_z = np.array(touching), np.array(accel_z)
    power = np.abs(np.fft.rfft(accel_z - accel_z.mean())) ** 2
    freq = np.fft.rfftfreq(len(accel_z), SAMPLE_S)
    return {
        "four_wheels_fraction": float(np.mean(touching == 4)),
        "mean_wheels_down": float(touching.mean()),
        "accel_z_sd_mps2": float(accel_z.std()),
        "accel_z_peak_hz": float(freq[np.argmax(power)]),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration-s", type=float, default=20.0)
    parser.add_argument("--speed-mps", type=float, default=0.6)
    parser.add_argument("--out", type=Path, default=Path("reports/benchmarks/running_gear.json"))
    args = parser.parse_args()
    grounds = {"flat": (0.0, 0.0), "relief_1cm": (0.01, 0.0), "relief_4cm_grit_1.5cm": (0.04, 0.015)}
    results = {}
    for name, (relief_m, grit_m) in grounds.items():
        elevation = ground(relief_m, grit_m)
        for gear, cfg in rovers().items():
            row = drive(elevation, cfg, args.speed_mps, args.duration_s)
            results.setdefault(name, {})[gear] = row
            print(
                f"{name:22s} {gear:6s} four wheels {row['four_wheels_fraction']:.2f}, "
                f"mean down {row['mean_wheels_down']:.2f}, accel z sd {row['accel_z_sd_mps2']:.2f} m/s^2 "
                f"(peak {row['accel_z_peak_hz']:.1f} Hz)"
            )
    write_json(args.out, {"speed_mps": args.speed_mps, "duration_s": args.duration_s, "grounds": results})


if __name__ == "__main__":
    main()
