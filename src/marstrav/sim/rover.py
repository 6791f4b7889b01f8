"""A four-wheel skid-steer rover (like the paper's HEXMAN base) and its path follower.

Frame ``base_link`` (REP 103): origin at the midpoint of the four wheel centres,
x forward, y left, z up. The chassis box sits ``chassis.offset_z_m`` above it. The
wheels are spheres (cleaner contact on an hfield than cylinders) on hinge joints
about y, each driven by a velocity actuator; with ``rover.suspension.enabled`` each wheel hub
hangs from the chassis on a sprung, damped slide joint along z; with
``rover.pivot.enabled`` the front wheels sit on an axle that rolls about x. All rover geoms are in
``GeomGroup.ROVER`` so LiDAR rays never see the rover.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from marstrav.configs.sim import ChassisConfig, ControllerConfig, DriveConfig, RoverConfig, SettleConfig, WheelConfig  # noqa: F401 - conf/rover
from marstrav.sim.sensors import SensorsConfig, add_sensor_mounts
from marstrav.sim.world import GeomGroup, World, WorldConfig, WorldInputError, build_world
from marstrav.terrain.product import TerrainProduct

WHEELS = ("front_left", "front_right", "rear_left", "rear_right")


def wheel_offsets_m(cfg: RoverConfig) -> np.ndarray:
    """(4, 3) wheel centres in base_link, in ``WHEELS`` order."""
    half_base, half_track = cfg.wheels.wheelbase_m / 2, cfg.wheels.track_m / 2
    return np.array(
        [
            [half_base, half_track, 0.0],
            [half_base, -half_track, 0.0],
            [-half_base, half_track, 0.0],
            [-half_base, -half_track, 0.0],
        ]
    )


def add_rover(spec: mujoco.MjSpec, cfg: RoverConfig) -> None:
    """Add body ``base_link`` (free joint), chassis, wheels and their actuators to ``spec``."""
    base = spec.worldbody.add_body(name="base_link", pos=[0, 0, 1])
    base.add_freejoint(name="rover_root")
    ch = cfg.chassis
    base.add_geom(
        name="chassis",
        type=mujoco.mjtGeom.mjGEOM_BOX,
        pos=[0, 0, ch.offset_z_m],
        size=[ch.length_m / 2, ch.width_m / 2, ch.height_m / 2],
        mass=ch.mass_kg,
        group=GeomGroup.ROVER,
        rgba=[0.85, 0.85, 0.8, 1],
    )
    wh = cfg.wheels
    offsets = wheel_offsets_m(cfg)
    axle = _add_front_axle(spec, base, offsets[:2].mean(axis=0), cfg) if cfg.pivot.enabled else None
    for name, offset in zip(WHEELS, offsets):
        if cfg.suspension.enabled:
            parent, pos = _add_spring(spec, base, name, offset, cfg), np.zeros(3)
        elif axle is not None and name.startswith("front"):
            parent, pos = axle, offset - np.asarray(axle.pos)
        else:
            parent, pos = base, offset
        wheel = parent.add_body(name=f"wheel_{name}", pos=list(pos))
        if parent is not base:
            # MuJoCo skips parent-child contacts only: a wheel on a joint of its own meets
            # the chassis box's side (its inner face is at the box's half-width) when it
            # rises or rolls
            exclude = spec.add_exclude()
            exclude.bodyname1, exclude.bodyname2 = "base_link", f"wheel_{name}"
        wheel.add_joint(
            name=f"wheel_{name}", type=mujoco.mjtJoint.mjJNT_HINGE, axis=[0, 1, 0], armature=0.005, damping=0.01
        )
        wheel.add_geom(
            name=f"wheel_{name}",
            type=mujoco.mjtGeom.mjGEOM_SPHERE,
            size=[wh.radius_m, 0, 0],
            mass=wh.mass_kg,
            friction=list(wh.friction),
            group=GeomGroup.ROVER,
            rgba=[0.15, 0.15, 0.15, 1],
        )
        actuator = spec.add_actuator(name=f"drive_{name}", target=f"wheel_{name}", trntype=mujoco.mjtTrn.mjTRN_JOINT)
        actuator.set_to_velocity(kv=cfg.drive.velocity_gain_nms)
        actuator.forcelimited = mujoco.mjtLimited.mjLIMITED_TRUE
        actuator.forcerange = [-cfg.drive.max_torque_nm, cfg.drive.max_torque_nm]


def _add_front_axle(spec: mujoco.MjSpec, base, centre_m: np.ndarray, cfg: RoverConfig):
    """The front axle: a beam between the front wheels on a hinge about base_link x at
    its centre. The chassis then stands on three points (the rear wheels and the pivot),
    so all four wheels keep the ground without a spring between ground and IMU."""
    pivot = cfg.pivot
    axle = base.add_body(name="front_axle", pos=list(centre_m))
    axle.add_joint(
        name="front_axle_roll",
        type=mujoco.mjtJoint.mjJNT_HINGE,
        axis=[1, 0, 0],
        damping=pivot.damping_nms,
        # MjSpec angles are in degrees unless the compiler says radians
        range=list(np.array([-1.0, 1.0]) * (pivot.range_deg if spec.compiler.degree else np.radians(pivot.range_deg))),
        limited=mujoco.mjtLimited.mjLIMITED_TRUE,
        armature=0.001,
    )
    # a light beam between the wheels
    _add_mass_geom(
        axle,
        "front_axle",
        0.5,
        type=mujoco.mjtGeom.mjGEOM_CAPSULE,
        fromto=[0, -cfg.wheels.track_m / 2, 0, 0, cfg.wheels.track_m / 2, 0],
        size=[0.02, 0, 0],
    )
    return axle


def _add_mass_geom(body, name: str, mass_kg: float, **shape) -> None:
    """A geom that only gives ``body`` mass (MuJoCo needs it on a jointed body): no contact."""
    body.add_geom(name=name, mass=mass_kg, contype=0, conaffinity=0, group=GeomGroup.ROVER, **shape)


def spring_constants(sprung_mass_kg: float, frequency_hz: float, damping_ratio: float) -> tuple[float, float]:
    """(stiffness N/m, damping N s/m) of a mass-spring-damper with that natural frequency
    and damping ratio: k = m (2 pi f)^2, c = 2 zeta sqrt(k m)."""
    k = sprung_mass_kg * (2 * np.pi * frequency_hz) ** 2
    return k, 2 * damping_ratio * np.sqrt(k * sprung_mass_kg)


def _add_spring(spec: mujoco.MjSpec, base, name: str, offset: np.ndarray, cfg: RoverConfig):
    """The hub body of one wheel: a slide joint along base_link z, sprung so that it
    sits at its nominal offset (q = 0) when the chassis rests level on four wheels."""
    sus = cfg.suspension
    sprung_kg = cfg.chassis.mass_kg / len(WHEELS)
    stiffness, damping = spring_constants(sprung_kg, sus.frequency_hz, sus.damping_ratio)
    load_n = sprung_kg * float(-spec.option.gravity[2])
    hub = base.add_body(name=f"hub_{name}", pos=list(offset))
    hub.add_joint(
        name=f"suspension_{name}",
        type=mujoco.mjtJoint.mjJNT_SLIDE,
        axis=[0, 0, 1],
        stiffness=stiffness,
        springref=-load_n / stiffness,  # ground pushes the hub up by load_n: at rest q = 0
        damping=damping,
        range=[-sus.travel_m, sus.travel_m],
        limited=mujoco.mjtLimited.mjLIMITED_TRUE,
        armature=0.001,
    )
    # a small mass, part of the unsprung wheel
    _add_mass_geom(hub, f"hub_{name}", 0.1, type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[0.02, 0, 0])
    return hub


@dataclass(frozen=True)
class DriveCommand:
    speed_mps: float
    yaw_rate_rps: float
    done: bool


class PurePursuit:
    """Follow a polyline (x, y) in metres at constant speed (Coulter 1992)."""

    def __init__(self, path_xy_m: np.ndarray, cfg: ControllerConfig):
        path = np.asarray(path_xy_m, dtype=float)
        if path.ndim != 2 or path.shape[1] != 2 or len(path) < 2 or not np.isfinite(path).all():
            raise WorldInputError(None, f"path must be a finite (n>=2, 2) array of x, y, got shape {path.shape}")
        keep = np.r_[True, np.linalg.norm(np.diff(path, axis=0), axis=1) > 1e-9]
        self.path = path[keep]
        if len(self.path) < 2:
            raise WorldInputError(None, "path has no length")
        self.arc_m = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(self.path, axis=0), axis=1))]
        self.cfg = cfg
        self.progress_m = 0.0

    @property
    def length_m(self) -> float:
        return float(self.arc_m[-1])

    def point_at(self, s_m: float) -> np.ndarray:
        s = float(np.clip(s_m, 0.0, self.length_m))
        return np.array([np.interp(s, self.arc_m, self.path[:, 0]), np.interp(s, self.arc_m, self.path[:, 1])])

    def _closest_arc_m(self, xy: np.ndarray) -> float:
        # Search only ahead of the last progress (plus a little back) so loops do not jump.
        a, b = self.path[:-1], self.path[1:]
        seg = b - a
        t = np.clip(np.einsum("ij,ij->i", xy - a, seg) / np.einsum("ij,ij->i", seg, seg), 0, 1)
        s = self.arc_m[:-1] + t * np.diff(self.arc_m)
        dist = np.linalg.norm(a + t[:, None] * seg - xy, axis=1)
        window = (s >= self.progress_m - self.cfg.lookahead_m) & (s <= self.progress_m + 3 * self.cfg.lookahead_m)
        dist = np.where(window, dist, np.inf)
        return float(s[np.argmin(dist)]) if np.isfinite(dist).any() else self.progress_m

    def command(self, x_m: float, y_m: float, yaw_rad: float) -> DriveCommand:
        xy = np.array([x_m, y_m])
        self.progress_m = max(self.progress_m, self._closest_arc_m(xy))
        goal = self.path[-1]
        if (
            self.progress_m >= self.length_m - self.cfg.goal_tolerance_m
            and np.linalg.norm(goal - xy) <= self.cfg.goal_tolerance_m
        ):
            return DriveCommand(0.0, 0.0, True)
        target = self.point_at(self.progress_m + self.cfg.lookahead_m)
        dx, dy = target - xy
        ahead = np.cos(yaw_rad) * dx + np.sin(yaw_rad) * dy
        left = -np.sin(yaw_rad) * dx + np.cos(yaw_rad) * dy
        distance_sq = max(ahead * ahead + left * left, 1e-9)
        curvature = 2.0 * left / distance_sq  # 2 sin(alpha) / L
        yaw_rate = float(np.clip(self.cfg.speed_mps * curvature, -self.cfg.max_yaw_rate_rps, self.cfg.max_yaw_rate_rps))
        return DriveCommand(self.cfg.speed_mps, yaw_rate, False)


class Rover:
    """Handles to the rover in a compiled world: drive it, read its pose."""

    def __init__(self, world: World, cfg: RoverConfig):
        model = world.model
        self.world, self.cfg = world, cfg
        self.body_id = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "base_link")
        if self.body_id < 0:
            raise WorldInputError(None, "the world has no rover: build it with add_rover")
        self.qpos_adr = model.jnt_qposadr[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, "rover_root")]
        self.qvel_adr = model.jnt_dofadr[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, "rover_root")]
        ids = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, f"drive_{w}") for w in WHEELS]
        self.left_actuators = np.array([ids[0], ids[2]])
        self.right_actuators = np.array([ids[1], ids[3]])

    def wheel_speeds_radps(self, speed_mps: float, yaw_rate_rps: float) -> tuple[float, float]:
        """Differential drive: (left, right) wheel speeds for a body speed and yaw rate."""
        half_track = self.cfg.wheels.track_m * self.cfg.controller.track_scale / 2
        limit = self.cfg.drive.max_wheel_speed_radps
        left = (speed_mps - yaw_rate_rps * half_track) / self.cfg.wheels.radius_m
        right = (speed_mps + yaw_rate_rps * half_track) / self.cfg.wheels.radius_m
        return float(np.clip(left, -limit, limit)), float(np.clip(right, -limit, limit))

    def yaw_rate_rps(self, data: mujoco.MjData) -> float:
        velocity = np.zeros(6)
        mujoco.mj_objectVelocity(self.world.model, data, mujoco.mjtObj.mjOBJ_BODY, self.body_id, velocity, 0)
        return float(velocity[2])

    def drive(self, data: mujoco.MjData, speed_mps: float, yaw_rate_rps: float) -> None:
        """Set wheel speeds for a body speed and yaw rate; skid slip is fed back from the yaw rate."""
        error = yaw_rate_rps - self.yaw_rate_rps(data)
        left, right = self.wheel_speeds_radps(speed_mps, yaw_rate_rps + self.cfg.controller.yaw_rate_gain * error)
        data.ctrl[self.left_actuators] = left
        data.ctrl[self.right_actuators] = right

    def pose_xy_yaw(self, data: mujoco.MjData) -> tuple[float, float, float]:
        x, y = data.xpos[self.body_id, :2]
        rot = data.xmat[self.body_id].reshape(3, 3)
        return float(x), float(y), float(np.arctan2(rot[1, 0], rot[0, 0]))

    def tilt_deg(self, data: mujoco.MjData) -> float:
        """Angle between base_link's z axis and the world's up: 0 level, 90 on its side."""
        return float(np.degrees(np.arccos(np.clip(data.xmat[self.body_id, 8], -1, 1))))

    def forward_speed_mps(self, data: mujoco.MjData) -> float:
        velocity = np.zeros(6)
        mujoco.mj_objectVelocity(self.world.model, data, mujoco.mjtObj.mjOBJ_BODY, self.body_id, velocity, 1)
        return float(velocity[3])

    def place(self, data: mujoco.MjData, x_m: float, y_m: float, yaw_rad: float) -> SettleResult:
        """Put the rover at (x, y, yaw) on the ground (rocks included), then let it settle."""
        return place_rover(self, data, x_m, y_m, yaw_rad)


@dataclass(frozen=True)
class SettleResult:
    settled: bool
    speed_mps: float
    tilt_deg: float


def _ground_under_m(world: World, data: mujoco.MjData, xy: np.ndarray) -> np.ndarray:
    """Highest surface (terrain or rock) under each point, by a ray straight down."""
    z_top = world.surface.z_range_m[1] + 20.0
    heights = np.empty(len(xy))
    geom = np.zeros(1, np.int32)
    for i, (x, y) in enumerate(xy):
        dist = mujoco.mj_ray(
            world.model,
            data,
            np.array([x, y, z_top]),
            np.array([0.0, 0.0, -1.0]),
            world.ray_geomgroup,
            1,
            -1,
            geom,
            None,
        )
        heights[i] = z_top - dist if dist >= 0 else world.surface.height_m(x, y)
    return heights


def place_rover(rover: Rover, data: mujoco.MjData, x_m: float, y_m: float, yaw_rad: float) -> SettleResult:
    """Reset ``data``, drop the rover aligned with the ground under its wheels, settle it."""
    world, cfg = rover.world, rover.cfg
    hx, hy = world.surface.half_size_m
    reach = np.hypot(cfg.wheels.wheelbase_m, cfg.wheels.track_m) / 2 + cfg.wheels.radius_m
    if abs(x_m) > hx - reach or abs(y_m) > hy - reach:
        raise WorldInputError(
            None,
            f"start ({x_m:.2f}, {y_m:.2f}) m is off the terrain (|x| <= {hx - reach:.2f}, |y| <= {hy - reach:.2f})",
        )
    model = world.model
    mujoco.mj_resetData(model, data)
    mujoco.mj_kinematics(model, data)
    c, s = np.cos(yaw_rad), np.sin(yaw_rad)
    offsets = wheel_offsets_m(cfg)[:, :2]
    wheels_xy = np.array([x_m, y_m]) + offsets @ np.array([[c, s], [-s, c]])
    ground = _ground_under_m(world, data, wheels_xy)
    # Fit the ground plane under the wheels: z = a + b*forward + c*left.
    design = np.c_[np.ones(4), offsets]
    a, slope_fwd, slope_left = np.linalg.lstsq(design, ground, rcond=None)[0]
    pitch, roll = -np.arctan(slope_fwd), np.arctan(slope_left)
    lift = np.max(ground - design @ [a, slope_fwd, slope_left])
    q = data.qpos[rover.qpos_adr : rover.qpos_adr + 7]
    q[:3] = [x_m, y_m, a + lift + cfg.wheels.radius_m + cfg.settle.drop_m]
    quat = np.zeros(4)
    mujoco.mju_euler2Quat(quat, np.array([roll, pitch, yaw_rad]), "XYZ")  # R = Rz Ry Rx
    q[3:] = quat
    data.ctrl[:] = 0.0  # velocity actuators at zero hold the wheels still
    steps = max(1, int(round(cfg.settle.duration_s / model.opt.timestep)))
    mujoco.mj_step(model, data, nstep=steps)
    speed = float(np.linalg.norm(data.qvel[rover.qvel_adr : rover.qvel_adr + 3]))
    return SettleResult(speed <= cfg.settle.max_speed_mps, speed, rover.tilt_deg(data))


def build_rover_world(
    terrain: TerrainProduct, sim: WorldConfig, rover: RoverConfig, sensors: SensorsConfig
) -> tuple[World, Rover]:
    """The world of ``terrain`` with the rover and its sensor mounts in it."""
    world = build_world(
        terrain, sim, attach=[lambda spec: add_rover(spec, rover), lambda spec: add_sensor_mounts(spec, sensors)]
    )
    return world, Rover(world, rover)
