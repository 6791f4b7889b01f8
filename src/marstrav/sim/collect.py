"""Drive one route in the simulator and record it as one ROS 2 bag.

A segment ends when the rover reaches the route's end. It fails, with the reason in
the manifest and no bag left behind, when the rover tilts past `max_tilt_deg`
(flipped), leaves the map, makes less than `stuck_min_progress_m` of progress in
`stuck_window_s` (stuck), or runs out of time.
"""

from __future__ import annotations

import time
import zlib
from dataclasses import dataclass, replace
from pathlib import Path

import mujoco
import numpy as np

from marstrav.configs.sim import CollectConfig  # noqa: F401 - conf/collect, re-exported
from marstrav.io.bags import BagWriter, Topics
from marstrav.sim.recorder import BagRecorder
from marstrav.sim.routes import Route
from marstrav.sim.rover import PurePursuit, Rover
from marstrav.sim.sensors import SensorsConfig, SensorSuite, state_time_s
from marstrav.sim.world import World


class SegmentFailed(Exception):
    """The rover flipped, got stuck, left the map or timed out."""


@dataclass
class SegmentResult:
    route_id: str
    status: str  # ok | failed
    reason: str | None
    sim_time_s: float
    wall_time_s: float
    distance_m: float
    counts: dict

    def to_dict(self) -> dict:
        return {
            "route_id": self.route_id,
            "status": self.status,
            "reason": self.reason,
            "sim_time_s": round(self.sim_time_s, 3),
            "distance_m": round(self.distance_m, 3),
            "counts": self.counts,
        }


def segment_seed(seed: int, route_id: str) -> int:
    """Noise seed of one segment: independent of which shard or process runs it."""
    return int(np.random.SeedSequence([int(seed), zlib.crc32(route_id.encode())]).generate_state(1)[0])


def time_limit_s(cfg: CollectConfig, length_m: float, speed_mps: float) -> float:
    """The time a drive of length_m at speed_mps may take before it has timed out."""
    return cfg.timeout_factor * length_m / speed_mps + cfg.stuck_window_s


class Watchdog:
    """Failure rules, checked on the ground-truth pose."""

    def __init__(self, world: World, rover: Rover, cfg: CollectConfig, limit_s: float):
        self.world, self.rover, self.cfg = world, rover, cfg
        self.limit_s = limit_s
        self.window_start_s, self.window_progress_m = 0.0, 0.0
        hx, hy = world.surface.half_size_m
        self.half_x, self.half_y = hx - cfg.map_margin_m, hy - cfg.map_margin_m

    def check(self, t_s: float, data: mujoco.MjData, progress_m: float) -> None:
        x, y, _ = self.rover.pose_xy_yaw(data)
        tilt = self.rover.tilt_deg(data)
        if tilt > self.cfg.max_tilt_deg:
            raise SegmentFailed(f"flipped: tilt {tilt:.0f} deg at t={t_s:.1f} s")
        if abs(x) > self.half_x or abs(y) > self.half_y:
            raise SegmentFailed(f"left the map at ({x:.1f}, {y:.1f}) m")
        if t_s > self.limit_s:
            raise SegmentFailed(f"timed out after {t_s:.0f} s at {progress_m:.1f} m")
        if t_s - self.window_start_s >= self.cfg.stuck_window_s:
            if progress_m - self.window_progress_m < self.cfg.stuck_min_progress_m:
                raise SegmentFailed(
                    f"stuck: {progress_m - self.window_progress_m:.2f} m in "
                    f"{self.cfg.stuck_window_s:.0f} s at {progress_m:.1f} m"
                )
            self.window_start_s, self.window_progress_m = t_s, progress_m


def drive_route(
    world: World,
    rover: Rover,
    sensors: SensorsConfig,
    route: Route,
    topics: Topics,
    cfg: CollectConfig,
    seed: int,
    bag_path: Path,
) -> SegmentResult:
    """Place the rover at the route's start, drive it at the route's speed, record."""
    started = time.perf_counter()
    data = mujoco.MjData(world.model)
    x0, y0 = route.waypoints_xy_m[0]
    # No ground patch to reset here: each segment's camera places it (RgbCamera).
    settle = rover.place(data, float(x0), float(y0), route.start_yaw_rad)
    if not settle.settled:
        return SegmentResult(
            route.route_id,
            "failed",
            f"did not settle at the start ({settle.speed_mps:.2f} m/s)",
            0.0,
            time.perf_counter() - started,
            0.0,
            {},
        )
    data.time = 0.0  # stamps count from the end of settling
    suite = SensorSuite.create(world, sensors, segment_seed(seed, route.route_id))
    controller = PurePursuit(route.waypoints_xy_m, replace(rover.cfg.controller, speed_mps=route.speed_mps))
    watchdog = Watchdog(world, rover, cfg, time_limit_s(cfg, route.length_m, route.speed_mps))
    t = 0.0
    try:
        with BagWriter(
            bag_path,
            compressed_images=cfg.compressed_images,
            image_format=cfg.image_format,
            jpeg_quality=cfg.jpeg_quality,
        ) as bag:
            recorder = BagRecorder(bag, topics, sensors, suite.camera.intrinsics, cfg.epoch_s)
            recorder.write_static_transforms()
            while True:
                command = controller.command(*rover.pose_xy_yaw(data))
                if command.done:
                    break
                rover.drive(data, command.speed_mps, command.yaw_rate_rps)
                mujoco.mj_step(world.model, data)
                t = state_time_s(world.model, data)
                sample_sensors(suite, recorder, data, t)
                watchdog.check(t, data, controller.progress_m)
            recorder.flush()
    except SegmentFailed as failure:
        return SegmentResult(
            route.route_id, "failed", str(failure), t, time.perf_counter() - started, controller.progress_m, {}
        )
    finally:
        suite.camera.close()
    return SegmentResult(
        route.route_id, "ok", None, t, time.perf_counter() - started, controller.progress_m, recorder.counts
    )


@dataclass
class Sampled:
    """What one physics step's due sensors gave (None: not due, or a scan that hit nothing)."""

    imu: object = None
    scan: object = None
    image: object = None
    pose: object = None


def sample_sensors(suite: SensorSuite, recorder: BagRecorder, data: mujoco.MjData, t_s: float) -> Sampled:
    """Take and record every sensor due at t_s (IMU, LiDAR, camera, ground truth, in that order)."""
    out = Sampled()
    if suite.imu.due(t_s):
        out.imu = suite.imu.sample(data)
        recorder.imu(out.imu)
    if suite.lidar.due(t_s):
        out.scan = suite.lidar.sample(data)
        if out.scan is not None:
            recorder.lidar(out.scan)
    if suite.camera.due(t_s):
        out.image = suite.camera.sample(data)
        recorder.camera(out.image)
    if suite.ground_truth.due(t_s):
        out.pose = suite.ground_truth.sample(data)
        recorder.pose(out.pose)
    return out
