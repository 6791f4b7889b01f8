"""The rover's sensors: LiDAR (Livox MID-360-like), RGB camera (RealSense D455 colour),
IMU (200 Hz) and ground-truth pose, each driven from simulation time.

Every sensor has a rate and the same face: ``due(t_s)`` says whether it wants a
sample at state time ``t_s``, ``sample(data)`` takes it. A collection loop steps
physics and asks each sensor in turn (`sim.collect`)::

    mujoco.mj_step(model, data)
    t = state_time_s(model, data)
    if suite.imu.due(t):
        sample = suite.imu.sample(data)

Time convention: right after ``mj_step`` MuJoCo's kinematics and ``sensordata``
describe the state at the *start* of that step, so samples are stamped
``data.time - timestep`` (``state_time_s``); all sensors share the convention.

Frames (REP 103/105): extrinsics are ``xyz_m`` + ``rpy_deg`` (R = Rz(yaw) Ry(pitch)
Rx(roll)) relative to ``base_link``; positive pitch tilts a sensor's x axis down.
LiDAR points are in ``lidar_link`` (x forward, z up); images in ``camera_optical``
(z forward, x right, y down); IMU readings in ``imu_link``.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import mujoco
import numpy as np

from marstrav.configs.sim import (  # noqa: F401 - conf/sensors
    CameraConfig,
    Extrinsic,
    GroundTruthConfig,
    ImuConfig,
    LidarConfig,
    SensorsConfig,
    rpy_matrix,
)
from marstrav.sim.raycast import Raycaster
from marstrav.sim.world import VISIBLE_GROUPS, World, WorldInputError

# Camera link (x forward, y left, z up) -> optical frame (z forward, x right, y down).
LINK_TO_OPTICAL = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])
# Optical frame -> MuJoCo camera frame (x right, y up, looks along -z).
OPTICAL_TO_MUJOCO = np.diag([1.0, -1.0, -1.0])
GOLDEN = (np.sqrt(5.0) - 1.0) / 2.0


def matrix_quat_wxyz(rotation: np.ndarray) -> np.ndarray:
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, np.ascontiguousarray(rotation, dtype=float).ravel())
    return quat


def state_time_s(model: mujoco.MjModel, data: mujoco.MjData) -> float:
    """Time of the state ``data``'s kinematics describe after ``mj_step`` (see module doc)."""
    return float(data.time - model.opt.timestep)


def static_transforms(sensors: SensorsConfig) -> list[tuple[str, str, np.ndarray, np.ndarray]]:
    """(parent, child, xyz_m, quat_wxyz) of every sensor frame, for ``/tf_static``."""
    base = sensors.ground_truth.frame_id
    lidar, cam, imu = sensors.lidar, sensors.camera, sensors.imu
    return [
        (base, lidar.frame_id, np.array(lidar.extrinsic.xyz_m), matrix_quat_wxyz(lidar.extrinsic.rotation())),
        (base, cam.link_frame_id, np.array(cam.extrinsic.xyz_m), matrix_quat_wxyz(cam.extrinsic.rotation())),
        (cam.link_frame_id, cam.frame_id, np.zeros(3), matrix_quat_wxyz(LINK_TO_OPTICAL)),
        (base, imu.frame_id, np.array(imu.extrinsic.xyz_m), matrix_quat_wxyz(imu.extrinsic.rotation())),
    ]


def camera_matrix(cfg: CameraConfig) -> np.ndarray:
    """Pinhole K for the optical frame; principal point at the image centre (OpenCV pixel centres)."""
    fx = cfg.width_px / 2 / np.tan(np.radians(cfg.hfov_deg) / 2)
    fy = cfg.height_px / 2 / np.tan(np.radians(cfg.vfov_deg) / 2)
    return np.array([[fx, 0.0, (cfg.width_px - 1) / 2], [0.0, fy, (cfg.height_px - 1) / 2], [0.0, 0.0, 1.0]])


def add_sensor_mounts(spec: mujoco.MjSpec, cfg: SensorsConfig, parent_body: str = "base_link") -> None:
    """Sites, the MuJoCo camera and the IMU's accelerometer/gyro on ``parent_body``."""
    body = spec.body(parent_body)
    if body is None:
        raise WorldInputError(None, f"no body {parent_body!r} to mount the sensors on")
    for sensor in (cfg.lidar, cfg.imu):
        body.add_site(
            name=sensor.frame_id,
            pos=list(sensor.extrinsic.xyz_m),
            quat=list(matrix_quat_wxyz(sensor.extrinsic.rotation())),
            size=[0.02, 0, 0],
        )
    cam = cfg.camera
    link = cam.extrinsic.rotation()
    body.add_site(
        name=cam.link_frame_id, pos=list(cam.extrinsic.xyz_m), quat=list(matrix_quat_wxyz(link)), size=[0.02, 0, 0]
    )
    camera = body.add_camera(
        name=cam.frame_id,
        pos=list(cam.extrinsic.xyz_m),
        quat=list(matrix_quat_wxyz(link @ LINK_TO_OPTICAL @ OPTICAL_TO_MUJOCO)),
    )
    k = camera_matrix(cam)
    pitch_m = 1e-6  # any pixel pitch: MuJoCo only uses focal length / sensor size
    camera.resolution = [cam.width_px, cam.height_px]
    camera.sensor_size = [cam.width_px * pitch_m, cam.height_px * pitch_m]
    camera.focal_pixel = [k[0, 0], k[1, 1]]
    spec.visual.global_.offwidth = max(spec.visual.global_.offwidth, cam.width_px)
    spec.visual.global_.offheight = max(spec.visual.global_.offheight, cam.height_px)
    for kind, name in (
        (mujoco.mjtSensor.mjSENS_ACCELEROMETER, "imu_accel"),
        (mujoco.mjtSensor.mjSENS_GYRO, "imu_gyro"),
    ):
        spec.add_sensor(name=name, type=kind, objtype=mujoco.mjtObj.mjOBJ_SITE, objname=cfg.imu.frame_id)


class RateClock:
    """Samples at ``rate_hz`` from the first ``due`` call; a late sample does not burst."""

    def __init__(self, rate_hz: float):
        self.period_s = 1.0 / rate_hz
        self.next_s: float | None = None

    def due(self, t_s: float) -> bool:
        return self.next_s is None or t_s >= self.next_s - 1e-9

    def tick(self, t_s: float) -> None:
        if self.next_s is None:
            self.next_s = t_s
        while self.next_s <= t_s + 1e-9:
            self.next_s += self.period_s


# ---------------------------------------------------------------- LiDAR


@dataclass(frozen=True)
class LidarScan:
    stamp_s: float  # time of the scan's first point
    frame_id: str
    points_m: np.ndarray  # float32 (n, 3) in the LiDAR frame at the time of each point
    intensity: np.ndarray  # float32 (n,), 0-255
    time_offset_s: np.ndarray  # float32 (n,), from stamp_s, increasing
    rays_cast: int


class LidarPattern:
    """A non-repetitive MID-360-like pattern: one turn per scan, scattered elevations.

    Point ``g`` (counted from the first scan) of scan ``g // n`` sits at azimuth
    2 pi (k / n + frac(scan * golden)) with k = g mod n, so every scan starts at a new
    angle, and at an elevation from the golden-ratio sequence frac(g * golden), which
    never repeats: directions do not repeat between scans and coverage keeps growing.
    """

    def __init__(self, cfg: LidarConfig):
        self.points_per_scan = max(1, int(round(cfg.points_per_s / cfg.rate_hz)))
        self.el_min, self.el_max = np.radians(cfg.elevation_min_deg), np.radians(cfg.elevation_max_deg)

    def angles_rad(self, first: int, count: int) -> tuple[np.ndarray, np.ndarray]:
        g = first + np.arange(count, dtype=np.int64)
        scan, k = np.divmod(g, self.points_per_scan)
        azimuth = 2 * np.pi * np.mod(k / self.points_per_scan + scan * GOLDEN, 1.0)
        elevation = self.el_min + (self.el_max - self.el_min) * np.mod(g * GOLDEN, 1.0)
        return azimuth, elevation

    def directions(self, first: int, count: int) -> np.ndarray:
        """Unit vectors in the sensor frame, (count, 3)."""
        azimuth, elevation = self.angles_rad(first, count)
        cos_el = np.cos(elevation)
        return np.stack([cos_el * np.cos(azimuth), cos_el * np.sin(azimuth), np.sin(elevation)], axis=1)


@dataclass
class _ScanBuffer:
    index: int
    points: list = field(default_factory=list)
    intensity: list = field(default_factory=list)
    times: list = field(default_factory=list)
    rays: int = 0


class Lidar:
    """Casts each scan in time slices as the rover moves, so points carry their own time."""

    def __init__(self, world: World, cfg: LidarConfig, rng: np.random.Generator):
        self.world, self.cfg, self.rng = world, cfg, rng
        self.site_id = mujoco.mj_name2id(world.model, mujoco.mjtObj.mjOBJ_SITE, cfg.frame_id)
        if self.site_id < 0:
            raise WorldInputError(None, f"no LiDAR site {cfg.frame_id!r}: mount the sensors first")
        self.pattern = LidarPattern(cfg)
        self.scan_period_s = self.pattern.points_per_scan / cfg.points_per_s
        self.clock = RateClock(1.0 / cfg.slice_s)
        self.start_s: float | None = None
        self.next_point = 0
        self.buffer = _ScanBuffer(0)
        self.raycaster = Raycaster(world, cfg.range_max_m, cfg.ray_backend)
        # Return strength follows the ground's brightness: a grey level per texture cell.
        self.albedo = (world.texture_rgb.astype(np.float32).mean(axis=2) / 255.0).astype(np.float32)

    def due(self, t_s: float) -> bool:
        return self.clock.due(t_s)

    def sample(self, data: mujoco.MjData) -> LidarScan | None:
        """Cast the points scheduled around now; return a scan when one completes."""
        t = state_time_s(self.world.model, data)
        self.clock.tick(t)
        if self.start_s is None:
            self.start_s = t
        # Points scheduled up to half a slice ahead use this slice's pose (error <= slice/2).
        end = int(np.floor((t - self.start_s + self.cfg.slice_s / 2) * self.cfg.points_per_s))
        finished = None
        n = self.pattern.points_per_scan
        while self.next_point < end:
            scan_end = (self.buffer.index + 1) * n
            stop = min(end, scan_end)
            self._cast(data, self.next_point, stop - self.next_point)
            self.next_point = stop
            if stop == scan_end:
                finished = self._finish()
        return finished

    def _cast(self, data: mujoco.MjData, first: int, count: int) -> None:
        dirs_sensor = self.pattern.directions(first, count)
        rotation = data.site_xmat[self.site_id].reshape(3, 3)
        origin = data.site_xpos[self.site_id].copy()
        dirs_world = np.ascontiguousarray(dirs_sensor @ rotation.T)
        dist, normal = self.raycaster.cast(data, origin, dirs_world)
        hit = (dist >= self.cfg.range_min_m) & (dist <= self.cfg.range_max_m)
        idx = np.flatnonzero(hit)
        noisy = dist[idx] + self.rng.normal(0.0, self.cfg.range_noise_std_m, len(idx))
        buf = self.buffer
        buf.points.append((dirs_sensor[idx] * noisy[:, None]).astype(np.float32))
        buf.intensity.append(self._intensity(origin, dirs_world[idx], dist[idx], normal[idx]))
        buf.times.append(self.start_s + (first + idx) / self.cfg.points_per_s)
        buf.rays += count

    def _intensity(self, origin, dirs, dist, normals) -> np.ndarray:
        """Return strength ~ surface albedo (the ground texture) x cos(incidence), 0-255."""
        hits = origin + dirs * dist[:, None]
        rows, cols = self.albedo.shape
        res = self.world.surface.resolution_m
        # The texture cell under each hit (TerrainProduct grid: row 0 north, column 0 west).
        col = np.clip(np.floor(hits[:, 0] / res + cols / 2), 0, cols - 1).astype(np.intp)
        row = np.clip(np.floor(rows / 2 - hits[:, 1] / res), 0, rows - 1).astype(np.intp)
        cos_incidence = np.abs(np.einsum("ij,ij->i", dirs, normals))
        return (255.0 * self.albedo[row, col] * np.minimum(cos_incidence, 1.0)).astype(np.float32)

    def _finish(self) -> LidarScan:
        buf = self.buffer
        stamp = self.start_s + buf.index * self.scan_period_s
        times = np.concatenate(buf.times) if buf.times else np.zeros(0)
        scan = LidarScan(
            stamp_s=float(stamp),
            frame_id=self.cfg.frame_id,
            points_m=np.concatenate(buf.points) if buf.points else np.zeros((0, 3), np.float32),
            intensity=np.concatenate(buf.intensity) if buf.intensity else np.zeros(0, np.float32),
            time_offset_s=(times - stamp).astype(np.float32),
            rays_cast=buf.rays,
        )
        self.buffer = _ScanBuffer(buf.index + 1)
        return scan


# ---------------------------------------------------------------- IMU


@dataclass(frozen=True)
class ImuSample:
    stamp_s: float
    frame_id: str
    specific_force_mps2: np.ndarray  # (3,) a - g in the IMU frame: +g up at rest
    angular_rate_rps: np.ndarray  # (3,) in the IMU frame


class Imu:
    """MuJoCo's accelerometer and gyro at the IMU site, plus white noise and a turn-on bias."""

    def __init__(self, world: World, cfg: ImuConfig, rng: np.random.Generator):
        model = world.model
        self.world, self.cfg, self.rng = world, cfg, rng
        self.accel_adr = self._adr(model, "imu_accel")
        self.gyro_adr = self._adr(model, "imu_gyro")
        self.accel_bias = rng.normal(0.0, cfg.accel_bias_std_mps2, 3)
        self.gyro_bias = rng.normal(0.0, cfg.gyro_bias_std_rps, 3)
        self.clock = RateClock(cfg.rate_hz)

    @staticmethod
    def _adr(model: mujoco.MjModel, name: str) -> int:
        sid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SENSOR, name)
        if sid < 0:
            raise WorldInputError(None, f"no sensor {name!r}: mount the sensors first")
        return int(model.sensor_adr[sid])

    def due(self, t_s: float) -> bool:
        return self.clock.due(t_s)

    def sample(self, data: mujoco.MjData) -> ImuSample:
        t = state_time_s(self.world.model, data)
        self.clock.tick(t)
        accel = data.sensordata[self.accel_adr : self.accel_adr + 3]
        gyro = data.sensordata[self.gyro_adr : self.gyro_adr + 3]
        return ImuSample(
            stamp_s=t,
            frame_id=self.cfg.frame_id,
            specific_force_mps2=accel + self.accel_bias + self.rng.normal(0.0, self.cfg.accel_noise_std_mps2, 3),
            angular_rate_rps=gyro + self.gyro_bias + self.rng.normal(0.0, self.cfg.gyro_noise_std_rps, 3),
        )


# ---------------------------------------------------------------- camera


@dataclass(frozen=True)
class CameraIntrinsics:
    """What ``sensor_msgs/CameraInfo`` needs (no distortion: plumb_bob with zeros)."""

    width_px: int
    height_px: int
    K: np.ndarray  # (3, 3)
    frame_id: str
    distortion_model: str = "plumb_bob"

    @property
    def D(self) -> np.ndarray:
        return np.zeros(5)

    @property
    def P(self) -> np.ndarray:
        return np.c_[self.K, np.zeros(3)]


@dataclass(frozen=True)
class CameraFrame:
    stamp_s: float
    frame_id: str
    rgb: np.ndarray  # uint8 (height, width, 3)


def load_triton_before_egl() -> None:
    """Import triton (torch's compiler, present with torch) before Mesa's EGL is loaded.

    Mesa's llvmpipe and triton each bring their own LLVM; importing triton after a
    renderer exists crashes the process (SIGSEGV), the other order works. A process that
    renders and then loads a costmap network (the navigate stage, a test session) needs
    triton in first.
    """
    try:
        import triton  # noqa: F401
    except ImportError:  # torch without triton: nothing to protect
        pass


class RgbCamera:
    """Renders the MuJoCo camera with ``mujoco.Renderer`` (shadows off for speed).

    It draws ``world.render_model()`` (the simulation's geoms without the hidden
    multi-million-triangle contact hfield and ray mesh) from the simulation's data.
    The render model lives as long as the process, a camera as long as a segment.
    """

    def __init__(self, world: World, cfg: CameraConfig):
        self.world, self.cfg = world, cfg
        self.model = world.render_model()
        self.camera_id = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_CAMERA, cfg.frame_id)
        if self.camera_id < 0:
            raise WorldInputError(None, f"no camera {cfg.frame_id!r}: mount the sensors first")
        # The offscreen framebuffer must hold the image (a model may be reused at another size).
        self.model.vis.global_.offwidth = max(self.model.vis.global_.offwidth, cfg.width_px)
        self.model.vis.global_.offheight = max(self.model.vis.global_.offheight, cfg.height_px)
        load_triton_before_egl()
        self.renderer = mujoco.Renderer(self.model, cfg.height_px, cfg.width_px)
        self.renderer.scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = False
        self.option = mujoco.MjvOption()
        self.option.geomgroup[:] = 0
        self.option.geomgroup[list(VISIBLE_GROUPS)] = 1
        self.intrinsics = CameraIntrinsics(cfg.width_px, cfg.height_px, camera_matrix(cfg), cfg.frame_id)
        self.near_geom = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_GEOM, "ground_near")
        # The camera alone moves the fine ground patch, with its own state that starts
        # empty: its first frame writes and uploads the patch for its own pose, whatever
        # an earlier segment left in the render model, so frames depend on the segment only.
        self.ground = dataclasses.replace(world.visual_ground, near_origin_rc=None)
        self.clock = RateClock(cfg.rate_hz)

    def due(self, t_s: float) -> bool:
        return self.clock.due(t_s)

    def sample(self, data: mujoco.MjData) -> CameraFrame:
        t = state_time_s(self.world.model, data)
        self.clock.tick(t)
        # The fine ground patch goes where the camera looks: ahead of it, along its heading.
        forward = -data.cam_xmat[self.camera_id].reshape(3, 3)[:2, 2]
        forward /= max(np.linalg.norm(forward), 1e-9)
        x, y = data.cam_xpos[self.camera_id, :2] + self.world.config.visual.near_lead_m * forward
        if self.ground.recentre(self.model, data, x, y):
            # Physics recomputes geom poses from the simulation model: move the patch there too.
            self.world.model.geom_pos[self.near_geom] = self.model.geom_pos[self.near_geom]
            self._upload_near_ground()
        self.renderer.update_scene(data, camera=self.camera_id, scene_option=self.option)
        return CameraFrame(t, self.cfg.frame_id, self.renderer.render().copy())

    def _upload_near_ground(self) -> None:
        # mujoco.Renderer keeps its GL context private; uploads need it current.
        if self.renderer._gl_context is not None:
            self.renderer._gl_context.make_current()
        context = self.renderer._mjr_context
        model = self.model
        mujoco.mjr_uploadHField(model, context, mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_HFIELD, "ground_near"))
        mujoco.mjr_uploadTexture(model, context, mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_TEXTURE, "ground_near"))

    def close(self) -> None:
        self.renderer.close()


# ---------------------------------------------------------------- ground truth


@dataclass(frozen=True)
class PoseSample:
    stamp_s: float
    frame_id: str  # child: base_link
    parent_frame_id: str  # map (the terrain's ENU frame)
    position_m: np.ndarray  # (3,) in map
    quat_wxyz: np.ndarray  # (4,) base_link -> map
    linear_velocity_mps: np.ndarray  # (3,) in base_link (nav_msgs/Odometry twist)
    angular_velocity_rps: np.ndarray  # (3,) in base_link


class GroundTruth:
    """The simulator's true pose and twist of ``base_link``."""

    def __init__(self, world: World, cfg: GroundTruthConfig):
        self.world, self.cfg = world, cfg
        self.body_id = mujoco.mj_name2id(world.model, mujoco.mjtObj.mjOBJ_BODY, cfg.frame_id)
        if self.body_id < 0:
            raise WorldInputError(None, f"no body {cfg.frame_id!r} for the ground truth")
        self.clock = RateClock(cfg.rate_hz)

    def due(self, t_s: float) -> bool:
        return self.clock.due(t_s)

    def sample(self, data: mujoco.MjData) -> PoseSample:
        t = state_time_s(self.world.model, data)
        self.clock.tick(t)
        velocity = np.zeros(6)  # [angular, linear], local frame
        mujoco.mj_objectVelocity(self.world.model, data, mujoco.mjtObj.mjOBJ_BODY, self.body_id, velocity, 1)
        return PoseSample(
            t,
            self.cfg.frame_id,
            self.cfg.parent_frame_id,
            data.xpos[self.body_id].copy(),
            data.xquat[self.body_id].copy(),
            velocity[3:].copy(),
            velocity[:3].copy(),
        )


@dataclass
class SensorSuite:
    lidar: Lidar
    camera: RgbCamera
    imu: Imu
    ground_truth: GroundTruth

    @classmethod
    def create(cls, world: World, cfg: SensorsConfig, seed: int) -> SensorSuite:
        """Independent seeded noise streams per sensor: same seed, same samples."""
        lidar_rng, imu_rng = (np.random.default_rng(s) for s in np.random.SeedSequence(seed).spawn(2))
        return cls(
            Lidar(world, cfg.lidar, lidar_rng),
            RgbCamera(world, cfg.camera),
            Imu(world, cfg.imu, imu_rng),
            GroundTruth(world, cfg.ground_truth),
        )

    def close(self) -> None:
        self.camera.close()
