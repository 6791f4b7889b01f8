"""``conf/sim``, ``conf/rover``, ``conf/sensors`` and ``conf/collect`` as typed dataclasses.

The schema composition checks (marstrav.schema) and the objects the simulator takes.
Every value is set in conf/; these classes hold no defaults. Only numpy is imported
here: Hydra's plugin scan imports the schema in every composing process (DVC's too).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from marstrav.config_types import check, fixed_tuples

INTEGRATORS = ("Euler", "RK4", "implicit", "implicitfast")
RAY_BACKENDS = ("embree", "mujoco")
IMAGE_FORMATS = ("jpeg", "png")


# ---- conf/sim: the world ----------------------------------------------------------


@dataclass
class ContactConfig:
    """Ground and rock contact (MuJoCo ``friction``, ``solref``, ``solimp``)."""

    friction: tuple[float, float, float]
    solref: tuple[float, float]
    solimp: tuple[float, float, float, float, float]

    def __post_init__(self) -> None:
        fixed_tuples(self, "sim.contact")


@dataclass
class VisualConfig:
    """What the camera sees: ground level of detail, light, sky, clipping."""

    near_size_m: float  # side of the fine ground patch, placed ahead of the camera
    near_lead_m: float  # patch centre this far ahead of the camera
    near_stride: int  # fine patch keeps every n-th DTM vertex
    far_stride: int  # coarse ground keeps every n-th DTM vertex
    far_drop_m: float  # coarse ground sits this far under the fine one
    recentre_m: float  # move the fine patch when the rover is this far off its centre
    camera_near_m: float  # near clip plane (MuJoCo's znear is relative to extent)
    sun_azimuth_deg: float  # direction the sunlight comes from, ENU
    sun_elevation_deg: float
    sun_diffuse: tuple[float, float, float]
    ambient: tuple[float, float, float]
    sky_zenith_rgb: tuple[float, float, float]
    sky_horizon_rgb: tuple[float, float, float]
    sphere_slices: int  # tessellation of rocks and wheels on screen (MuJoCo default 28)

    def __post_init__(self) -> None:
        fixed_tuples(self, "sim.visual")
        for name in ("near_stride", "far_stride"):
            check(getattr(self, name) >= 1, f"sim.visual.{name}", f"must be >= 1, got {getattr(self, name)}")


@dataclass
class WorldConfig:
    """``conf/sim``: physics options of the world."""

    timestep_s: float
    gravity_mps2: float  # magnitude; conf/labels takes it from here
    integrator: str
    contact_stride: int  # >1 decimates the contact hfield (faster, coarser contact)
    hfield_base_m: float  # thickness of the solid under the lowest point
    rock_cell_m: float  # rocks are grouped into one static body per cell (faster rays)
    contact: ContactConfig
    visual: VisualConfig

    def __post_init__(self) -> None:
        check(self.timestep_s > 0, "sim.timestep_s", f"must be > 0, got {self.timestep_s}")
        check(self.gravity_mps2 > 0, "sim.gravity_mps2", f"must be > 0, got {self.gravity_mps2}")
        check(self.contact_stride >= 1, "sim.contact_stride", f"must be >= 1, got {self.contact_stride}")
        check(
            self.integrator in INTEGRATORS,
            "sim.integrator",
            f"{self.integrator!r} is not a MuJoCo integrator ({', '.join(INTEGRATORS)})",
        )


# ---- conf/rover -----------------------------------------------------------------


@dataclass
class ChassisConfig:
    length_m: float
    width_m: float
    height_m: float
    mass_kg: float
    offset_z_m: float  # box centre above base_link


@dataclass
class WheelConfig:
    radius_m: float
    mass_kg: float
    wheelbase_m: float  # front to rear axle
    track_m: float  # left to right wheel centres
    friction: tuple[float, float, float]  # sliding, torsional, rolling

    def __post_init__(self) -> None:
        fixed_tuples(self, "rover.wheels")


@dataclass
class DriveConfig:
    velocity_gain_nms: float  # wheel torque per rad/s of speed error
    max_torque_nm: float
    max_wheel_speed_radps: float


@dataclass
class ControllerConfig:
    """Pure pursuit at constant commanded speed."""

    speed_mps: float
    lookahead_m: float
    max_yaw_rate_rps: float
    track_scale: float  # skid steer turns as if the track were wider (MuJoCo sphere wheels)
    yaw_rate_gain: float  # feedback on the measured yaw rate, like a gyro-closed drive loop
    goal_tolerance_m: float


@dataclass
class SettleConfig:
    duration_s: float
    drop_m: float  # start this far above the ground, then let it settle
    max_speed_mps: float  # settled when the chassis moves slower than this


@dataclass
class SuspensionConfig:
    """Sprung wheels: a slide joint along base_link z between chassis and each wheel hub."""

    enabled: bool = False  # false: wheels fixed to the chassis (the rigid rover)
    frequency_hz: float = 2.5  # natural frequency of the sprung mass on one wheel's spring
    damping_ratio: float = 0.5
    travel_m: float = 0.05  # the joint's range, +- this from the static position


@dataclass
class PivotConfig:
    """An oscillating front axle: both front wheels on one beam that rolls about base_link x."""

    enabled: bool = False  # false: front wheels fixed to the chassis
    range_deg: float = 15.0  # roll of the axle against the chassis, +- this
    damping_nms: float = 0.5  # viscous damping of the pivot (N m s / rad)


@dataclass
class RoverConfig:
    """``conf/rover``."""

    chassis: ChassisConfig
    wheels: WheelConfig
    drive: DriveConfig
    controller: ControllerConfig
    settle: SettleConfig
    suspension: SuspensionConfig = field(default_factory=SuspensionConfig)
    pivot: PivotConfig = field(default_factory=PivotConfig)

    def __post_init__(self) -> None:
        for key, value in (
            ("rover.wheels.radius_m", self.wheels.radius_m),
            ("rover.chassis.mass_kg", self.chassis.mass_kg),
            ("rover.wheels.mass_kg", self.wheels.mass_kg),
            ("rover.controller.lookahead_m", self.controller.lookahead_m),
        ):
            check(value > 0, key, f"must be > 0, got {value}")
        if self.suspension.enabled:
            for key in ("frequency_hz", "damping_ratio", "travel_m"):
                value = getattr(self.suspension, key)
                check(value > 0, f"rover.suspension.{key}", f"must be > 0, got {value}")
        if self.pivot.enabled:
            check(
                0 < self.pivot.range_deg < 90,
                "rover.pivot.range_deg",
                f"must be in (0, 90), got {self.pivot.range_deg}",
            )
            check(self.pivot.damping_nms >= 0, "rover.pivot.damping_nms", f"must be >= 0, got {self.pivot.damping_nms}")
            check(
                not self.suspension.enabled,
                "rover.pivot.enabled",
                "excludes rover.suspension.enabled: set one of them false",
            )


# ---- conf/sensors ---------------------------------------------------------------


def rpy_matrix(rpy_deg) -> np.ndarray:
    """Rotation R = Rz(yaw) Ry(pitch) Rx(roll) from roll, pitch, yaw in degrees."""
    roll, pitch, yaw = np.radians(np.asarray(rpy_deg, dtype=float))
    cr, sr, cp, sp, cy, sy = np.cos(roll), np.sin(roll), np.cos(pitch), np.sin(pitch), np.cos(yaw), np.sin(yaw)
    return np.array(
        [
            [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr],
        ]
    )


@dataclass
class Extrinsic:
    xyz_m: tuple[float, float, float]
    rpy_deg: tuple[float, float, float]

    def __post_init__(self) -> None:
        fixed_tuples(self, "sensors.*.extrinsic")

    def rotation(self) -> np.ndarray:
        return rpy_matrix(self.rpy_deg)


@dataclass
class LidarConfig:
    frame_id: str
    extrinsic: Extrinsic
    rate_hz: float
    points_per_s: float
    elevation_min_deg: float
    elevation_max_deg: float
    range_min_m: float
    range_max_m: float
    range_noise_std_m: float
    slice_s: float  # rays of one time slice share the sensor pose of that slice
    ray_backend: str  # embree | mujoco: same hits (raycast.py), embree about 10x faster

    def __post_init__(self) -> None:
        check(
            -90 <= self.elevation_min_deg < self.elevation_max_deg <= 90,
            "sensors.lidar.elevation_max_deg",
            f"limits must satisfy -90 <= min < max <= 90, got {self.elevation_min_deg}, {self.elevation_max_deg}",
        )
        check(
            0 <= self.range_min_m < self.range_max_m,
            "sensors.lidar.range_max_m",
            f"ranges must satisfy 0 <= range_min_m < range_max_m, got {self.range_min_m}, {self.range_max_m}",
        )
        for name in ("rate_hz", "points_per_s", "slice_s"):
            check(getattr(self, name) > 0, f"sensors.lidar.{name}", f"must be > 0, got {getattr(self, name)}")
        check(
            self.ray_backend in RAY_BACKENDS,
            "sensors.lidar.ray_backend",
            f"must be one of {RAY_BACKENDS}, got {self.ray_backend!r}",
        )


@dataclass
class CameraConfig:
    frame_id: str
    link_frame_id: str
    extrinsic: Extrinsic
    width_px: int
    height_px: int
    rate_hz: float
    hfov_deg: float
    vfov_deg: float

    def __post_init__(self) -> None:
        check(self.rate_hz > 0, "sensors.camera.rate_hz", f"must be > 0, got {self.rate_hz}")


@dataclass
class ImuConfig:
    frame_id: str
    extrinsic: Extrinsic
    rate_hz: float
    accel_noise_std_mps2: float  # white noise per sample
    gyro_noise_std_rps: float
    accel_bias_std_mps2: float  # turn-on bias, drawn once per run
    gyro_bias_std_rps: float

    def __post_init__(self) -> None:
        check(self.rate_hz > 0, "sensors.imu.rate_hz", f"must be > 0, got {self.rate_hz}")


@dataclass
class GroundTruthConfig:
    frame_id: str
    parent_frame_id: str
    rate_hz: float

    def __post_init__(self) -> None:
        check(self.rate_hz > 0, "sensors.ground_truth.rate_hz", f"must be > 0, got {self.rate_hz}")


@dataclass
class SensorsConfig:
    """``conf/sensors``."""

    lidar: LidarConfig
    camera: CameraConfig
    imu: ImuConfig
    ground_truth: GroundTruthConfig


# ---- conf/collect ---------------------------------------------------------------


@dataclass
class ShardConfig:
    """This run's share of the routes: index, index + count, ..."""

    index: int  # checked against count where the routes are sharded (sim.stage.shard_routes)
    count: int


@dataclass
class CollectConfig:
    """``conf/collect``: how the stage runs, failure rules and recording options."""

    n_jobs: int  # parallel processes (also the later per-bag stages')
    shard: ShardConfig
    max_tilt_deg: float
    stuck_window_s: float
    stuck_min_progress_m: float
    timeout_factor: float  # of the time the route takes at its speed
    map_margin_m: float
    epoch_s: float  # ROS stamp of simulation time 0
    compressed_images: bool
    image_format: str  # of CompressedImage: jpeg (as RealSense drivers send) or png
    jpeg_quality: int

    def __post_init__(self) -> None:
        check(
            self.image_format in IMAGE_FORMATS,
            "collect.image_format",
            f"must be one of {IMAGE_FORMATS}, got {self.image_format!r}",
        )
