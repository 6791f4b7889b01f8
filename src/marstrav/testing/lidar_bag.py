"""An analytic LiDAR world for tests and benchmarks: a bag with known ground truth.

No simulator: a flat ground (z = 0), vertical poles and half-buried spheres are
ray-cast in numpy from a MID-360-like pattern (360 deg azimuth, -7..+52 deg
elevation in the LiDAR frame, which is pitched down on its mount), while the rover
drives a known smooth path: still, a cosine speed ramp, then a constant-curvature
arc, with a constant roll and pitch of the base. Each point is cast from the sensor
pose at its own time in the sweep, so scans carry the real motion distortion.

The bag holds what a rover's would: /tf_static (base_link -> lidar_link, imu_link),
PointCloud2 with per-point time offsets, 200 Hz IMU (specific force
f = R_world_imu^T (a - g) at the IMU's mount point, angular rate in the IMU frame), and
nav_msgs/Odometry ground truth of base_link in ``map``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from marstrav.io.bags import TOPICS, BagWriter, Topics
from marstrav.odometry.trajectory import NS_PER_S

MARS_GRAVITY_MPS2 = np.array([0.0, 0.0, -3.721])


@dataclass(frozen=True)
class Drive:
    """The rover's path: still, ramp up, then an arc at speed_mps and yaw_rate_radps."""

    duration_s: float = 5.0
    still_s: float = 0.6
    ramp_s: float = 1.0
    speed_mps: float = 0.5
    yaw_rate_radps: float = 0.15
    roll_rad: float = 0.03  # constant tilt of the base against gravity
    pitch_rad: float = -0.04
    base_height_m: float = 0.4
    start_ns: int = 1_700_000_000 * NS_PER_S  # a real-clock epoch: checks absolute stamps


@dataclass(frozen=True)
class Mounts:
    """Sensor extrinsics T_base_sensor: translation (m) and ZYX Euler (yaw, pitch, roll) in deg."""

    lidar_xyz_m: tuple = (0.25, 0.0, 0.6)
    lidar_ypr_deg: tuple = (0.0, 15.0, 0.0)  # positive pitch about y: nose down (REP 103)
    imu_xyz_m: tuple = (0.05, -0.05, 0.15)
    imu_ypr_deg: tuple = (90.0, 0.0, 180.0)  # upside down and turned: tests the extrinsic

    def lidar_rotation(self) -> Rotation:
        return Rotation.from_euler("ZYX", self.lidar_ypr_deg, degrees=True)

    def imu_rotation(self) -> Rotation:
        return Rotation.from_euler("ZYX", self.imu_ypr_deg, degrees=True)


@dataclass(frozen=True)
class LidarPattern:
    """A rotating scan: n_azimuth columns over sweep_s, n_elevation rows per column.

    Each scan jitters every ray by up to one grid step (seeded), so the pattern never
    repeats: with a fixed pattern the ground returns travel with the sensor and
    point-to-point ICP on flat ground sticks (the MID-360's rosette avoids it too).
    """

    n_azimuth: int = 360
    n_elevation: int = 24
    elevation_min_deg: float = -7.0
    elevation_max_deg: float = 52.0
    rate_hz: float = 10.0
    sweep_s: float = 0.1
    range_max_m: float = 70.0
    range_noise_m: float = 0.0

    def column_offsets_s(self) -> np.ndarray:
        """(n_azimuth,) time offset of each azimuth column within the sweep."""
        return np.arange(self.n_azimuth) / self.n_azimuth * self.sweep_s

    def directions(self, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
        """(unit rays (n, 3) in the LiDAR frame, column index (n,)), azimuth-major."""
        step_az = 2 * np.pi / self.n_azimuth
        step_el = np.radians(self.elevation_max_deg - self.elevation_min_deg) / max(self.n_elevation - 1, 1)
        column = np.repeat(np.arange(self.n_azimuth), self.n_elevation)
        row = np.tile(np.arange(self.n_elevation), self.n_azimuth)
        az = (column + rng.uniform(0, 1, len(column))) * step_az
        row_jittered = np.clip(row + rng.uniform(-0.5, 0.5, len(row)), 0, self.n_elevation - 1)
        el = np.radians(self.elevation_min_deg) + row_jittered * step_el
        rays = np.stack([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)], axis=1)
        return rays, column


@dataclass(frozen=True)
class Scene:
    """Obstacles on the z = 0 ground: spheres (centre, radius), poles (xy, radius, height)."""

    sphere_centres_m: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    sphere_radii_m: np.ndarray = field(default_factory=lambda: np.zeros(0))
    pole_xy_m: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    pole_radii_m: np.ndarray = field(default_factory=lambda: np.zeros(0))
    pole_heights_m: np.ndarray = field(default_factory=lambda: np.zeros(0))


class BaseState:
    """Base pose and motion at times t (s after the start): all arrays over t."""

    def __init__(self, drive: Drive, t_s: np.ndarray):
        t_s = np.asarray(t_s, dtype=np.float64)
        V, ramp = drive.speed_mps, drive.ramp_s
        tau = np.clip((t_s - drive.still_s) / ramp, 0.0, 1.0)
        speed = V * (1 - np.cos(np.pi * tau)) / 2
        ramping = (tau > 0) & (tau < 1)
        accel_along = np.where(ramping, V * np.pi * np.sin(np.pi * tau) / (2 * ramp), 0.0)
        s = V * ramp * (tau - np.sin(np.pi * tau) / np.pi) / 2
        s = s + V * np.maximum(t_s - drive.still_s - ramp, 0.0)  # distance along the path
        kappa = drive.yaw_rate_radps / V if V else 0.0  # curvature (1/m) of the arc
        yaw = kappa * s
        heading = np.stack([np.cos(yaw), np.sin(yaw), np.zeros_like(yaw)], axis=1)
        normal = np.stack([-np.sin(yaw), np.cos(yaw), np.zeros_like(yaw)], axis=1)
        if kappa:
            x, y = np.sin(yaw) / kappa, (1 - np.cos(yaw)) / kappa
        else:
            x, y = s, np.zeros_like(s)
        self.position = np.stack([x, y, np.full_like(s, drive.base_height_m)], axis=1)
        pitch, roll = np.full_like(yaw, drive.pitch_rad), np.full_like(yaw, drive.roll_rad)
        self.rotation = Rotation.from_euler("ZYX", np.stack([yaw, pitch, roll], axis=1))
        self.velocity = speed[:, None] * heading
        self.acceleration = accel_along[:, None] * heading + (speed**2 * kappa)[:, None] * normal
        self.omega_world = np.stack([np.zeros_like(s), np.zeros_like(s), kappa * speed], axis=1)
        self.alpha_world = np.stack([np.zeros_like(s), np.zeros_like(s), kappa * accel_along], axis=1)

    def point_acceleration(self, offset_base_m: np.ndarray) -> np.ndarray:
        """World acceleration of a point fixed on the base: a + alpha x r + w x (w x r)."""
        r = self.rotation.apply(offset_base_m)
        w = self.omega_world
        return self.acceleration + np.cross(self.alpha_world, r) + np.cross(w, np.cross(w, r))


def random_scene(
    drive: Drive,
    seed: int = 0,
    n_spheres: int = 60,
    n_poles: int = 60,
    half_extent_m: float = 18.0,
    clearance_m: float = 1.5,
) -> Scene:
    """Obstacles scattered around the path, none within clearance_m of it."""
    rng = np.random.default_rng(seed)
    path_xy = BaseState(drive, np.linspace(0, drive.duration_s, 200)).position[:, :2]
    centre = path_xy.mean(axis=0)

    def clear_spots(n):
        spots = []
        while len(spots) < n:
            xy = centre + rng.uniform(-half_extent_m, half_extent_m, 2)
            if np.min(np.linalg.norm(path_xy - xy, axis=1)) > clearance_m:
                spots.append(xy)
        return np.array(spots).reshape(-1, 2)

    sphere_xy, pole_xy = clear_spots(n_spheres), clear_spots(n_poles)
    radii = rng.uniform(0.3, 1.0, n_spheres)
    sinking = rng.uniform(0.2, 0.6, n_spheres)  # half-buried boulders
    return Scene(
        sphere_centres_m=np.column_stack([sphere_xy, radii * (1 - 2 * sinking)]),
        sphere_radii_m=radii,
        pole_xy_m=pole_xy,
        pole_radii_m=rng.uniform(0.08, 0.3, n_poles),
        pole_heights_m=rng.uniform(1.5, 3.5, n_poles),
    )


# ---- ray casting -----------------------------------------------------------------------


def cast_rays(origins: np.ndarray, directions: np.ndarray, scene: Scene) -> np.ndarray:
    """Distance (m) along each unit ray to the first hit; inf where nothing is hit."""
    ground = _hit_ground(origins, directions)
    spheres = _hit_spheres(origins, directions, scene)
    return np.minimum.reduce([ground, spheres, _hit_poles(origins, directions, scene)])


def _hit_ground(o: np.ndarray, d: np.ndarray) -> np.ndarray:
    with np.errstate(divide="ignore", invalid="ignore"):
        lam = -o[:, 2] / d[:, 2]
    return np.where((d[:, 2] < 0) & (lam > 0), lam, np.inf)


def _hit_spheres(o: np.ndarray, d: np.ndarray, scene: Scene) -> np.ndarray:
    if len(scene.sphere_radii_m) == 0:
        return np.full(len(o), np.inf)
    c, r = scene.sphere_centres_m, scene.sphere_radii_m
    ox, oy, oz = (o[:, k : k + 1] - c[:, k] for k in range(3))  # (n, k) origin - centre
    b = ox * d[:, 0:1] + oy * d[:, 1:2] + oz * d[:, 2:3]
    disc = b * b - (ox * ox + oy * oy + oz * oz - r * r)
    lam = -b - np.sqrt(np.maximum(disc, 0.0))
    return np.where((disc >= 0) & (lam > 0), lam, np.inf).min(axis=1)


def _hit_poles(o: np.ndarray, d: np.ndarray, scene: Scene) -> np.ndarray:
    if len(scene.pole_radii_m) == 0:
        return np.full(len(o), np.inf)
    xy, r = scene.pole_xy_m, scene.pole_radii_m
    ox, oy = o[:, 0:1] - xy[:, 0], o[:, 1:2] - xy[:, 1]  # vertical cylinders: xy only
    dx, dy = d[:, 0:1], d[:, 1:2]
    a = dx * dx + dy * dy
    b = ox * dx + oy * dy
    disc = b * b - a * (ox * ox + oy * oy - r * r)
    with np.errstate(divide="ignore", invalid="ignore"):
        lam = (-b - np.sqrt(np.maximum(disc, 0.0))) / a
    z = o[:, 2:3] + lam * d[:, 2:3]
    hit = (disc >= 0) & (lam > 0) & (z >= 0) & (z <= scene.pole_heights_m)
    return np.where(hit, lam, np.inf).min(axis=1)


def lidar_scan(
    drive: Drive,
    mounts: Mounts,
    pattern: LidarPattern,
    scene: Scene,
    sweep_start_s: float,
    rng: np.random.Generator,
) -> tuple[np.ndarray, np.ndarray]:
    """(points (n, 3) in the LiDAR frame at each point's time, time offsets (n,) s)."""
    rays, column = pattern.directions(rng)
    column_s = pattern.column_offsets_s()
    base = BaseState(drive, sweep_start_s + column_s)  # one sensor pose per azimuth column
    R_world_lidar = (base.rotation * mounts.lidar_rotation()).as_matrix()
    origins = base.position + base.rotation.apply(np.asarray(mounts.lidar_xyz_m, dtype=float))
    ranges = cast_rays(origins[column], np.einsum("nij,nj->ni", R_world_lidar[column], rays), scene)
    if pattern.range_noise_m:
        ranges = ranges + rng.normal(0.0, pattern.range_noise_m, len(ranges))
    keep = ranges < pattern.range_max_m
    return rays[keep] * ranges[keep, None], column_s[column[keep]]


# ---- the bag ---------------------------------------------------------------------------


def write_synthetic_bag(
    path: str | Path,
    drive: Drive = Drive(),
    mounts: Mounts = Mounts(),
    pattern: LidarPattern = LidarPattern(),
    scene: Scene | None = None,
    topics: Topics = TOPICS,
    imu_rate_hz: float = 200.0,
    odometry_rate_hz: float = 50.0,
    with_lidar: bool = True,
    seed: int = 0,
) -> Path:
    """Write the drive as a ROS 2 bag (see module doc); returns its path."""
    scene = random_scene(drive, seed) if scene is None else scene
    rng = np.random.default_rng(seed + 1)
    with BagWriter(path) as bag:
        bag.write_tf_static(_tf_entries(mounts))
        if with_lidar:
            _write_scans(bag, topics.lidar, drive, mounts, pattern, scene, rng)
        _write_imu(bag, topics.imu, drive, mounts, imu_rate_hz)
        _write_ground_truth(bag, topics.odometry, drive, odometry_rate_hz)
    return Path(path)


def _tf_entries(mounts: Mounts) -> list[tuple]:
    return [
        ("base_link", "lidar_link", mounts.lidar_xyz_m, mounts.lidar_rotation().as_quat()),
        ("base_link", "imu_link", mounts.imu_xyz_m, mounts.imu_rotation().as_quat()),
    ]


def _times_s(duration_s: float, rate_hz: float) -> np.ndarray:
    return np.arange(int(np.floor(duration_s * rate_hz + 1e-9))) / rate_hz


def _stamp(drive: Drive, t_s: np.ndarray) -> np.ndarray:
    return drive.start_ns + np.round(np.asarray(t_s) * NS_PER_S).astype(np.int64)


def _write_scans(bag, topic, drive, mounts, pattern, scene, rng) -> None:
    for t in _times_s(drive.duration_s - pattern.sweep_s, pattern.rate_hz):
        xyz, offsets = lidar_scan(drive, mounts, pattern, scene, t, rng)
        intensity = np.full(len(xyz), 100.0, dtype=np.float32)
        bag.write_pointcloud(topic, int(_stamp(drive, t)), "lidar_link", xyz, intensity, offsets)


def _write_imu(bag, topic, drive, mounts, rate_hz) -> None:
    t = _times_s(drive.duration_s, rate_hz)
    base = BaseState(drive, t)
    R_world_imu = base.rotation * mounts.imu_rotation()
    accel = base.point_acceleration(np.asarray(mounts.imu_xyz_m, dtype=float))
    specific_force = R_world_imu.inv().apply(accel - MARS_GRAVITY_MPS2)
    gyro = R_world_imu.inv().apply(base.omega_world)
    bag.write_imu_batch(topic, _stamp(drive, t), "imu_link", specific_force, gyro)


def _write_ground_truth(bag, topic, drive, rate_hz) -> None:
    t = _times_s(drive.duration_s, rate_hz)
    base = BaseState(drive, t)
    quat = base.rotation.as_quat()
    velocity_base = base.rotation.inv().apply(base.velocity)
    omega_base = base.rotation.inv().apply(base.omega_world)
    for i, stamp in enumerate(_stamp(drive, t).tolist()):
        bag.write_odometry(topic, stamp, "map", "base_link", base.position[i], quat[i], velocity_base[i], omega_base[i])
