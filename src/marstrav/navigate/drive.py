"""One closed-loop drive: sense, map, plan, follow, until the goal, a failure or the timeout.

Steps, per physics step of the simulator (`marstrav.sim.collect` records the sensors
the same way, with the same noise seed per pair, so every source of a pair drives
through the same sensor noise):

1. Sensors are sampled and recorded to the drive's bag; each scan goes through the
   online odometry (`online.OnlineOdometry`) and the frame builder (`online.OnlineFrames`).
2. At ``navigate.replan_hz`` (simulated time), the newest frame goes to the costmap
   source; its BEV costmap is fused into the local map at the frame's odometry pose;
   A* plans from the rover's odometry pose to the goal (`planner.plan_on_map`), its
   grid zigzags pulled straight where that costs no more (`planner.smoothed_points`);
   the plan being followed stays unless the new one is cheaper by more than
   ``keep_plan_margin`` on the updated map (each switch turns the rover, and a
   skid-steer rover's IMU cost also measures turning); the local map and the plan
   followed are recorded (`bag`).
3. Pure pursuit (`marstrav.sim.rover.PurePursuit`, at ``navigate.speed_mps``) follows the
   plan on the odometry pose. Before the first plan, the path is the straight line to
   the goal (the rover starts facing it and never stands: a standing rover's TC cell
   is the formula's ds -> 0 limit, not terrain).

The goal is known in odom, the frame of the rover's start pose (a mission's goal
relative to where the rover stands). The drive ends:
- success: the ground truth within ``goal_tolerance_m`` of the goal;
- lost: the odometry believes the rover is at the goal while the ground truth is
  farther than the tolerance;
- flipped, left the map, stuck or timed out: the simulate stage's rules
  (`marstrav.sim.collect.Watchdog`), with the time limit of a route of the pair's
  straight-line length;
- no plan: A* found no path (the local map walls the rover in).
"""

from __future__ import annotations

import time
from collections import deque
from dataclasses import dataclass, replace
from pathlib import Path

import mujoco
import numpy as np
from scipy.spatial.transform import Rotation

from marstrav.bev_grid import BevGrid
from marstrav.configs.navigate import NavigateConfig
from marstrav.configs.sim import CollectConfig
from marstrav.data.build import BuildContext
from marstrav.data.colour import Camera
from marstrav.io.bags import CameraFrame, PointCloud, Topics
from marstrav.navigate.bag import ODOMETRY_TOPIC, NavigationBagWriter
from marstrav.navigate.local_map import LocalCostMap
from marstrav.navigate.online import OnlineFrames, OnlineOdometry
from marstrav.navigate.pairs import NavPair
from marstrav.navigate.planner import PlanningError, map_cell_costs, plan_on_map, polyline_cost, smoothed_points
from marstrav.navigate.sources import CostmapSource, NavFrame
from marstrav.odometry.config import OdometryConfig
from marstrav.sim.collect import SegmentFailed, Watchdog, sample_sensors, segment_seed, time_limit_s
from marstrav.sim.recorder import BagRecorder, stamp_ns, wxyz_to_xyzw
from marstrav.sim.rover import PurePursuit, Rover
from marstrav.sim.sensors import (
    SensorsConfig,
    SensorSuite,
    camera_matrix,
    state_time_s,
    static_transforms,
)
from marstrav.sim.world import World

ODOM_FRAME = "odom"
PATH_SPACING_M = 0.2  # the ground-truth path kept in the record: one point per cell
CONTROLLER_TOLERANCE_SHARE = 0.5
GT_KEPT = 50  # ground-truth samples kept (50 Hz: 1 s) to place a frame 0.1-0.2 s old


@dataclass(frozen=True)
class DriveSetup:
    """What every drive of a run shares."""

    navigate: NavigateConfig
    collect: CollectConfig
    odometry: OdometryConfig
    build: BuildContext  # the dataset stage's frame settings (accumulation, crop, image size)
    grid: BevGrid  # the costmap sources' grid (conf/bev)
    topics: Topics


@dataclass
class DriveOutcome:
    status: str  # ok | failed
    success: bool
    reason: str | None
    time_s: float
    path_xy_m: np.ndarray  # (n, 2) ground truth, map frame, every physics step
    n_replans: int
    wall_time_s: float

    @property
    def path_length_m(self) -> float:
        return float(np.linalg.norm(np.diff(self.path_xy_m, axis=0), axis=1).sum()) if len(self.path_xy_m) > 1 else 0.0


def decimated_path(path_xy_m: np.ndarray, spacing_m: float = PATH_SPACING_M) -> np.ndarray:
    """The first point, then each point at least spacing_m from the last kept one, and the end."""
    path = np.asarray(path_xy_m, dtype=np.float64).reshape(-1, 2)
    if len(path) == 0:
        return path
    kept = [0]
    for k in range(1, len(path)):
        if np.hypot(*(path[k] - path[kept[-1]])) >= spacing_m:
            kept.append(k)
    if kept[-1] != len(path) - 1:
        kept.append(len(path) - 1)
    return path[kept]


def sensor_rig(sensors: SensorsConfig) -> tuple[np.ndarray, np.ndarray, Camera]:
    """(T_base_lidar, T_base_imu, camera) from the sensors' config, as the bag's /tf_static holds them."""
    from marstrav.io.messages import transform_matrix

    T = {child: transform_matrix(xyz, wxyz_to_xyzw(q)) for _parent, child, xyz, q in static_transforms(sensors)}
    cam = sensors.camera
    T_base_optical = T[cam.link_frame_id] @ T[cam.frame_id]
    K = camera_matrix(cam)
    camera = Camera(K, np.zeros(5), "plumb_bob", int(cam.width_px), int(cam.height_px), T_base_optical)
    return T[sensors.lidar.frame_id], T[sensors.imu.frame_id], camera


def xy_yaw(T: np.ndarray) -> tuple[float, float, float]:
    return float(T[0, 3]), float(T[1, 3]), float(np.arctan2(T[1, 0], T[0, 0]))


def to_odom(xy_m, start_xy_yaw: tuple[float, float, float]) -> np.ndarray:
    """A map-frame point in the frame of the start pose (x along the start heading)."""
    x0, y0, yaw0 = start_xy_yaw
    dx, dy = float(xy_m[0]) - x0, float(xy_m[1]) - y0
    c, s = np.cos(yaw0), np.sin(yaw0)
    return np.array([c * dx + s * dy, -s * dx + c * dy])


def _jpeg_round_trip(rgb: np.ndarray, collect: CollectConfig) -> np.ndarray:
    """The image as the bag (and so the dataset) holds it: JPEG-decoded when recorded compressed."""
    if not collect.compressed_images:
        return rgb
    from marstrav.io.messages import compressed_image_msg, compressed_image_rgb

    return compressed_image_rgb(compressed_image_msg(0, "", rgb, collect.image_format, collect.jpeg_quality))


class _Loop:
    """The drive's state between physics steps."""

    def __init__(self, world: World, rover: Rover, sensors: SensorsConfig, pair: NavPair, source, setup: DriveSetup):
        self.world, self.rover, self.pair, self.source, self.setup = world, rover, pair, source, setup
        T_base_lidar, T_base_imu, camera = sensor_rig(sensors)
        self.odometry = OnlineOdometry(setup.odometry, T_base_lidar, T_base_imu)
        self.frames = OnlineFrames(setup.build, camera, T_base_lidar)
        self.local_map = LocalCostMap(setup.navigate.local_map)
        # The controller aims at half the success tolerance: its odometry pose is up to a
        # scan old, and stopping at the tolerance itself would leave the truth just outside it.
        self.controller_cfg = replace(
            rover.cfg.controller,
            speed_mps=setup.navigate.speed_mps,
            goal_tolerance_m=CONTROLLER_TOLERANCE_SHARE * setup.navigate.goal_tolerance_m,
        )
        self.start_gt: tuple[float, float, float] | None = None  # map pose at the first scan: odom's origin
        self.goal_odom: np.ndarray | None = None
        self.controller: PurePursuit | None = None
        self.plan_is_final = False
        self.next_replan_s = 0.0
        self.n_replans = 0
        self.gt_world = np.eye(4)
        self.gt_history: deque[tuple[int, np.ndarray]] = deque(maxlen=GT_KEPT)

    def gt_at(self, stamp: int) -> np.ndarray:
        """The ground-truth pose sampled nearest stamp (the oracle reads the map where the frame was)."""
        if not self.gt_history:
            return self.gt_world.copy()
        return min(self.gt_history, key=lambda item: abs(item[0] - stamp))[1].copy()

    def on_scan(self, cloud: PointCloud, data: mujoco.MjData, bag: NavigationBagWriter) -> None:
        if self.start_gt is None:
            self.start_gt = self.rover.pose_xy_yaw(data)
            self.goal_odom = to_odom(self.pair.goal_xy_m, self.start_gt)
            self.controller = PurePursuit(np.array([[0.0, 0.0], self.goal_odom]), self.controller_cfg)
            self.plan_is_final = True
            T0 = self.gt_world
            bag.write_tf_static([("map", ODOM_FRAME, T0[:3, 3], Rotation.from_matrix(T0[:3, :3]).as_quat())])
        if self.odometry.scan(cloud, self.gt_world) is not None:
            self.frames.add_scan(cloud)
            self.frames.update(self.odometry.poses(ODOM_FRAME, self.setup.odometry.base_frame))

    def replan(self, t_s: float, bag: NavigationBagWriter, epoch_s: float) -> None:
        if t_s < self.next_replan_s or self.goal_odom is None:
            return
        frame = self.frames.latest()
        if frame is None:
            return
        self.next_replan_s = t_s + 1.0 / self.setup.navigate.replan_hz
        nav_frame = NavFrame(frame.stamp_ns, frame.points, frame.image, frame.T_odom_base, self.gt_at(frame.stamp_ns))
        cost, known = self.source.costmap(nav_frame)
        x, y, yaw = xy_yaw(frame.T_odom_base)
        self.local_map.recentre(x, y)
        self.local_map.fuse(cost, known, self.setup.grid, (x, y, yaw))
        here = xy_yaw(self.odometry.latest)
        try:
            plan = plan_on_map(self.local_map, here[:2], self.goal_odom, self.setup.navigate.planner)
        except PlanningError as err:
            raise SegmentFailed(f"no plan: {err}") from None
        planner = self.setup.navigate.planner
        points = smoothed_points(plan, self.local_map, planner)
        if len(points) < 2:
            points = np.array([here[:2], plan.goal_xy_m])
        if self._keeps_current(points, here[:2]):
            points = self.controller.path
        else:
            self.controller = PurePursuit(points, self.controller_cfg)
            self.plan_is_final = not plan.goal_projected
        stamp = stamp_ns(epoch_s, t_s)
        bag.write_local_map(stamp, ODOM_FRAME, self.local_map)
        bag.write_plan(stamp, ODOM_FRAME, points)
        self.n_replans += 1

    def _keeps_current(self, new_points: np.ndarray, here_xy) -> bool:
        """Whether the plan being followed, from the rover on, still costs at most (1 +
        keep_plan_margin) x the new one on the updated map and ends where it does."""
        if self.controller is None or self.n_replans == 0:
            return False
        old = self.controller
        if np.hypot(*(old.path[-1] - new_points[-1])) > self.local_map.cell_size_m:
            return False  # another target (a projected goal moves with the map)
        ahead = old.path[old.arc_m > old.progress_m]
        remaining = np.vstack([np.asarray(here_xy)[None, :], ahead]) if len(ahead) else None
        if remaining is None or len(remaining) < 2:
            return False
        planner = self.setup.navigate.planner
        cost = map_cell_costs(self.local_map, planner.unknown_cost)
        keep = polyline_cost(remaining, self.local_map, cost, planner.alpha)
        new = polyline_cost(new_points, self.local_map, cost, planner.alpha)
        return keep <= (1.0 + self.setup.navigate.keep_plan_margin) * new

    def command(self):
        pose = self.odometry.latest
        x, y, yaw = xy_yaw(pose) if pose is not None else (0.0, 0.0, 0.0)
        return self.controller.command(x, y, yaw)


def drive_pair(
    world: World,
    rover: Rover,
    sensors: SensorsConfig,
    pair: NavPair,
    source: CostmapSource,
    setup: DriveSetup,
    seed: int,
    bag_path: Path,
) -> DriveOutcome:
    """Drive one pair with one source, recording the bag at bag_path (module doc)."""
    started = time.perf_counter()
    collect, nav = setup.collect, setup.navigate
    data = mujoco.MjData(world.model)
    x0, y0 = pair.start_xy_m
    settle = rover.place(data, float(x0), float(y0), pair.start_yaw_rad)
    if not settle.settled:
        return DriveOutcome(
            "failed", False, f"did not settle at the start ({settle.speed_mps:.2f} m/s)", 0.0,
            np.array([pair.start_xy_m]), 0, time.perf_counter() - started,
        )  # fmt: skip
    data.time = 0.0
    suite = SensorSuite.create(world, sensors, segment_seed(seed, pair.pair_id))
    loop = _Loop(world, rover, sensors, pair, source, setup)
    watchdog = Watchdog(world, rover, collect, time_limit_s(collect, pair.straight_line_m, nav.speed_mps))
    path = [rover.pose_xy_yaw(data)[:2]]
    driven_m, t, outcome = 0.0, 0.0, None
    try:
        with NavigationBagWriter(
            bag_path,
            compressed_images=collect.compressed_images,
            image_format=collect.image_format,
            jpeg_quality=collect.jpeg_quality,
        ) as bag:
            recorder = BagRecorder(bag, setup.topics, sensors, suite.camera.intrinsics, collect.epoch_s)
            recorder.write_static_transforms()
            try:
                while outcome is None:
                    command = loop.command() if loop.controller is not None else None
                    if command is not None and command.done and loop.plan_is_final:
                        gap = float(np.hypot(path[-1][0] - pair.goal_xy_m[0], path[-1][1] - pair.goal_xy_m[1]))
                        outcome = (
                            "failed",
                            f"lost: the odometry put the rover at the goal, the ground truth {gap:.2f} m from it",
                        )
                        break
                    if command is None or command.done:
                        rover.drive(data, nav.speed_mps, 0.0)  # no plan yet, or at a projected goal: keep going
                    else:
                        rover.drive(data, command.speed_mps, command.yaw_rate_rps)
                    mujoco.mj_step(world.model, data)
                    t = state_time_s(world.model, data)
                    _sense(suite, recorder, loop, bag, data, t, collect.epoch_s)
                    loop.replan(t, bag, collect.epoch_s)
                    xy = rover.pose_xy_yaw(data)[:2]
                    driven_m += float(np.hypot(xy[0] - path[-1][0], xy[1] - path[-1][1]))
                    path.append(xy)
                    if np.hypot(xy[0] - pair.goal_xy_m[0], xy[1] - pair.goal_xy_m[1]) <= nav.goal_tolerance_m:
                        outcome = ("ok", None)
                        break
                    watchdog.check(t, data, driven_m)
            except SegmentFailed as failure:
                outcome = ("failed", str(failure))
            recorder.flush()
    finally:
        suite.camera.close()
    status, reason = outcome
    return DriveOutcome(
        status, status == "ok", reason, t, np.array(path), loop.n_replans, time.perf_counter() - started
    )


def _sense(suite: SensorSuite, recorder: BagRecorder, loop: _Loop, bag, data, t_s: float, epoch_s: float) -> None:
    """Record each due sensor (as the simulate stage does) and hand the rover's own to the loop."""
    got = sample_sensors(suite, recorder, data, t_s)
    if got.imu is not None:
        loop.odometry.imu(stamp_ns(epoch_s, got.imu.stamp_s), got.imu.angular_rate_rps)
    if got.scan is not None:
        scan = got.scan
        cloud = PointCloud(
            stamp_ns(epoch_s, scan.stamp_s),
            scan.frame_id,
            scan.points_m,
            scan.intensity,
            scan.time_offset_s.astype(np.float64),
        )
        loop.on_scan(cloud, data, bag)
        pose = loop.odometry.latest
        if pose is not None:
            quat = Rotation.from_matrix(pose[:3, :3]).as_quat()
            bag.write_odometry(
                ODOMETRY_TOPIC, cloud.stamp_ns, ODOM_FRAME, loop.setup.odometry.base_frame, pose[:3, 3], quat
            )
    if got.image is not None:
        rgb = _jpeg_round_trip(got.image.rgb, loop.setup.collect)
        loop.frames.add_image(CameraFrame(stamp_ns(epoch_s, got.image.stamp_s), got.image.frame_id, rgb))
    if got.pose is not None:
        loop.gt_world = _pose_matrix(got.pose.position_m, got.pose.quat_wxyz)
        loop.gt_history.append((stamp_ns(epoch_s, got.pose.stamp_s), loop.gt_world))


def _pose_matrix(position_m, quat_wxyz) -> np.ndarray:
    T = np.eye(4)
    mat = np.zeros(9)
    mujoco.mju_quat2Mat(mat, np.asarray(quat_wxyz, dtype=np.float64))
    T[:3, :3] = mat.reshape(3, 3)
    T[:3, 3] = position_m
    return T
