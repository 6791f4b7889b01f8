"""Simulator speed on a default terrain, on one core.

    MUJOCO_GL=egl .venv/bin/python benchmarks/simulate.py [--terrain rocky] [--sim-s 10]

Builds the experiment's terrain (procedural, rocks baked into the 0.05 m DTM, large
rocks as bodies), the world with the rover and sensors from conf/{sim,rover,sensors},
then measures, in CPU seconds of this process (llvmpipe pinned to one thread):

- LiDAR rays/s: whole scans through ``Lidar`` (pattern, ray casting, noise,
  intensity) at the configured rate and backend (Embree ground + MuJoCo rocks), and
  with the ``mujoco`` backend (mj_multiRay on the mesh twin and the rocks), plus each
  backend bare on the same rays, from several start poses;
- physics steps/s: the rover following a path (controller included);
- camera frames/s at the default and at the paper's 1280 x 720 resolution;
- real-time factor of the whole loop (physics, controller, every sensor at its
  default rate): simulated seconds per CPU second.

Prints the figures and writes reports/benchmarks/simulate.json.
"""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("PYOPENGL_PLATFORM", "egl")
os.environ.setdefault("LP_NUM_THREADS", "1")  # llvmpipe: render on one core like the rest
os.environ.setdefault("OMP_NUM_THREADS", "1")

import argparse
import dataclasses
import platform
import time
from pathlib import Path

import mujoco
import numpy as np

from marstrav.io.files import write_json
from marstrav.sim.raycast import Raycaster
from marstrav.sim.rover import PurePursuit, build_rover_world
from marstrav.sim.sensors import Lidar, RgbCamera, SensorsConfig, SensorSuite, state_time_s
from marstrav.sim.stage import sim_configs

ROOT = Path(__file__).resolve().parents[1]
TARGET_RAYS_PER_S = 1_000_000
TARGET_REAL_TIME_FACTOR = 2.0


def cpu_s() -> float:
    return time.process_time()


def load_terrain(name: str):
    from hydra.utils import instantiate

    from marstrav.config import compose

    cfg = compose()
    return instantiate(cfg.terrains[name]).build(), cfg


def start_poses(world, count: int, rng: np.random.Generator, path_m: float) -> list[tuple[float, float, float]]:
    """Start poses spread over the map whose straight path ahead stays 2 m clear of large rocks."""
    hx, hy = world.surface.half_size_m
    rocks = np.array([world.model.geom_pos[g][:2] for g in world.rock_geom_ids]).reshape(-1, 2)
    poses = []
    while len(poses) < count:
        x, y, yaw = rng.uniform(-0.5 * hx, 0.5 * hx), rng.uniform(-0.5 * hy, 0.5 * hy), rng.uniform(-np.pi, np.pi)
        a, b = np.array([x, y]), np.array([x + path_m * np.cos(yaw), y + path_m * np.sin(yaw)])
        t = np.clip((rocks - a) @ (b - a) / path_m**2, 0, 1) if len(rocks) else np.zeros(0)
        if not len(rocks) or np.linalg.norm(a + t[:, None] * (b - a) - rocks, axis=1).min() > 2.0:
            poses.append((x, y, yaw))
    return poses


def bench_lidar(world, rover, data, poses, cfg, seed: int) -> dict:
    """Rays/s of whole scans, through the sensor, its bare backend and bare mj_multiRay."""
    rays = hits = 0
    lidar_s = 0.0
    cast_s = [0.0, 0.0]  # the sensor's backend, bare; mj_multiRay
    mujoco_rays = Raycaster(world, cfg.range_max_m, "mujoco")
    for i, pose in enumerate(poses):
        rover.place(data, *pose)
        lidar = Lidar(world, cfg, np.random.default_rng(seed + i))
        mujoco.mj_forward(world.model, data)
        lidar.raycaster.cast(data, np.zeros(3), np.array([[0.0, 0.0, -1.0]]))  # BVH build (once) outside the timing
        scan = None
        while scan is None:
            mujoco.mj_step(world.model, data)
            start = cpu_s()
            scan = lidar.sample(data)
            lidar_s += cpu_s() - start
        rays += scan.rays_cast
        hits += len(scan.points_m)
        # The same rays once more, bare: the ray casting alone, without the sensor's numpy work,
        # through the configured backend and through mj_multiRay on mesh + rocks.
        dirs = lidar.pattern.directions(0, scan.rays_cast) @ data.site_xmat[lidar.site_id].reshape(3, 3).T
        origin = data.site_xpos[lidar.site_id].copy()
        slice_n = max(1, int(round(cfg.points_per_s * cfg.slice_s)))
        for caster in (lidar.raycaster, mujoco_rays):
            start = cpu_s()
            for k in range(0, scan.rays_cast, slice_n):
                caster.cast(data, origin, dirs[k : k + slice_n])
            cast_s[caster is mujoco_rays] += cpu_s() - start
    bare_s, mujoco_s = cast_s
    return {
        "points_per_s": cfg.points_per_s,
        "rays_per_slice": int(round(cfg.points_per_s * cfg.slice_s)),
        "ray_backend": cfg.ray_backend,
        "rays": rays,
        "hit_fraction": hits / rays,
        "lidar_rays_per_s": rays / lidar_s,
        "backend_rays_per_s": rays / bare_s,
        "mujoco_multiray_rays_per_s": rays / mujoco_s,
    }


def drive_path(pose, length_m: float = 12.0) -> np.ndarray:
    x, y, yaw = pose
    return np.array([[x, y], [x + length_m * np.cos(yaw), y + length_m * np.sin(yaw)]])


def bench_physics(world, rover, data, pose, steps: int) -> dict:
    rover.place(data, *pose)
    follower = PurePursuit(
        drive_path(pose, length_m=steps * world.model.opt.timestep * 0.6 + 2.0), rover.cfg.controller
    )
    start = cpu_s()
    for _ in range(steps):
        command = follower.command(*rover.pose_xy_yaw(data))
        rover.drive(data, command.speed_mps, command.yaw_rate_rps)
        mujoco.mj_step(world.model, data)
    elapsed = cpu_s() - start
    return {
        "steps_per_s": steps / elapsed,
        "timestep_s": world.model.opt.timestep,
        "physics_real_time_factor": steps * world.model.opt.timestep / elapsed,
    }


def bench_camera(world, rover, data, pose, cfg, frames: int) -> dict:
    """Frames/s of ``RgbCamera.sample`` while the rover drives (patch recentring included)."""
    rover.place(data, *pose)
    camera = RgbCamera(world, cfg)
    elapsed = 0.0
    try:
        camera.sample(data)  # the first frame uploads the textures
        for _ in range(frames):
            for _ in range(40):  # 0.2 s of driving between frames, as at 5 Hz
                rover.drive(data, 0.6, 0.0)
                mujoco.mj_step(world.model, data)
            start = cpu_s()
            camera.sample(data)
            elapsed += cpu_s() - start
    finally:
        camera.close()
    return {"width_px": cfg.width_px, "height_px": cfg.height_px, "frames_per_s": frames / elapsed}


def bench_collection(world, rover, data, pose, sensors: SensorsConfig, sim_s: float, seed: int) -> dict:
    """The whole loop at default rates: physics, controller and every sensor."""
    rover.place(data, *pose)
    suite = SensorSuite.create(world, sensors, seed)
    follower = PurePursuit(drive_path(pose, length_m=0.6 * sim_s + 5.0), rover.cfg.controller)
    counts = dict.fromkeys(("lidar", "camera", "imu", "ground_truth"), 0)
    steps = int(round(sim_s / world.model.opt.timestep))
    try:
        start = cpu_s()
        for _ in range(steps):
            command = follower.command(*rover.pose_xy_yaw(data))
            rover.drive(data, command.speed_mps, command.yaw_rate_rps)
            mujoco.mj_step(world.model, data)
            t = state_time_s(world.model, data)
            for name in counts:
                sensor = getattr(suite, name)
                if sensor.due(t) and sensor.sample(data) is not None:
                    counts[name] += 1
        elapsed = cpu_s() - start
    finally:
        suite.close()
    return {
        "sim_s": sim_s,
        "cpu_s": elapsed,
        "real_time_factor": sim_s / elapsed,
        "samples": counts,
        "distance_m": float(np.hypot(*(np.array(rover.pose_xy_yaw(data)[:2]) - pose[:2]))),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--terrain", default="rocky", help="a terrain of the composed config (terrains.<name>)")
    parser.add_argument("--sim-s", type=float, default=10.0, help="simulated seconds of the whole-loop run")
    parser.add_argument("--poses", type=int, default=4)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, default=ROOT / "reports" / "benchmarks" / "simulate.json")
    args = parser.parse_args()

    wall = time.perf_counter()
    start = cpu_s()
    terrain, cfg = load_terrain(args.terrain)
    terrain_s = cpu_s() - start
    sim, rover_cfg, sensors = sim_configs(cfg)[:3]
    start = cpu_s()
    world, rover = build_rover_world(terrain, sim, rover_cfg, sensors)
    build_s = cpu_s() - start
    data = mujoco.MjData(world.model)
    poses = start_poses(world, args.poses, np.random.default_rng(args.seed), path_m=0.6 * args.sim_s + 5.0)

    mujoco_lidar = dataclasses.replace(sensors.lidar, ray_backend="mujoco")
    physics = bench_physics(world, rover, data, poses[0], steps=2000)
    paper_camera = dataclasses.replace(sensors.camera, width_px=1280, height_px=720)
    result = {
        "terrain": {
            "name": terrain.name,
            "grid": list(terrain.shape),
            "resolution_m": terrain.resolution_m,
            "extent_m": list(terrain.extent_m),
            "large_rocks": int(len(terrain.rocks)),
            "build_cpu_s": terrain_s,
        },
        "world": {
            "build_cpu_s": build_s,
            "ngeom": int(world.model.ngeom),
            "ray_mesh_triangles": int(world.model.nmeshface),
        },
        "lidar_default": bench_lidar(world, rover, data, poses, sensors.lidar, args.seed),
        "lidar_mujoco_backend": bench_lidar(world, rover, data, poses, mujoco_lidar, args.seed),
        "physics": physics,
        "camera_default": bench_camera(world, rover, data, poses[1 % len(poses)], sensors.camera, frames=20),
        "camera_paper_scale": bench_camera(world, rover, data, poses[1 % len(poses)], paper_camera, frames=3),
        "collection_default_rates": bench_collection(world, rover, data, poses[0], sensors, args.sim_s, args.seed),
        "machine": {
            "python": platform.python_version(),
            "mujoco": mujoco.__version__,
            "cpu_count": os.cpu_count(),
            "processor": platform.processor() or platform.machine(),
            "timing": "process CPU seconds, LP_NUM_THREADS=1",
        },
        "wall_s": None,
    }
    rays = result["lidar_default"]["lidar_rays_per_s"]
    rtf = result["collection_default_rates"]["real_time_factor"]
    result["targets"] = {
        "lidar_rays_per_s": TARGET_RAYS_PER_S,
        "lidar_met": rays >= TARGET_RAYS_PER_S,
        "real_time_factor": TARGET_REAL_TIME_FACTOR,
        "real_time_factor_met": rtf >= TARGET_REAL_TIME_FACTOR,
    }
    result["wall_s"] = time.perf_counter() - wall
    write_json(args.out, result)

    print(
        f"terrain {terrain.name}: {terrain.shape[0]}x{terrain.shape[1]} at {terrain.resolution_m} m, "
        f"{len(terrain.rocks)} large rocks; world built in {build_s:.1f} s CPU"
    )
    for key in ("lidar_default", "lidar_mujoco_backend"):
        r = result[key]
        print(
            f"LiDAR {key} ({r['ray_backend']}, {r['points_per_s']:,.0f} points/s): {r['lidar_rays_per_s']:,.0f} "
            f"rays/s through the sensor, {r['backend_rays_per_s']:,.0f} bare backend, "
            f"{r['mujoco_multiray_rays_per_s']:,.0f} bare mj_multiRay ({r['rays_per_slice']} rays/slice, "
            f"{100 * r['hit_fraction']:.0f} % hits)"
        )
    print(f"physics: {physics['steps_per_s']:,.0f} steps/s ({physics['physics_real_time_factor']:.0f}x real time)")
    for key in ("camera_default", "camera_paper_scale"):
        r = result[key]
        print(f"camera {r['width_px']}x{r['height_px']}: {r['frames_per_s']:.1f} frames/s")
    c = result["collection_default_rates"]
    print(
        f"whole loop at default rates: {c['real_time_factor']:.2f}x real time ({c['sim_s']:.0f} s simulated "
        f"in {c['cpu_s']:.1f} s CPU), samples {c['samples']}"
    )
    print(
        f"targets: LiDAR >= {TARGET_RAYS_PER_S:,} rays/s {'met' if result['targets']['lidar_met'] else 'MISSED'}, "
        f"real time >= {TARGET_REAL_TIME_FACTOR}x {'met' if result['targets']['real_time_factor_met'] else 'MISSED'}"
    )
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
