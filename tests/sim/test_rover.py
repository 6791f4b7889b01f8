"""Rover physics and path following: Mars gravity at rest, commanded speed, no flips."""

import dataclasses

import mujoco
import numpy as np
import pytest

from marstrav.sim.rover import ControllerConfig, PurePursuit, build_rover_world
from marstrav.sim.sensors import Imu
from marstrav.sim.world import WorldInputError
from marstrav.testing.config import typed_config
from marstrav.testing.terrain import terrain_from_elevation

RES_M = 0.05
G_MARS = 3.72076


def flat_world(width_m=14.0, height_m=8.0, rover=typed_config("rover")):
    rows, cols = int(height_m / RES_M), int(width_m / RES_M)
    terrain = terrain_from_elevation("flat", np.zeros((rows, cols), np.float32), RES_M)
    world, handle = build_rover_world(terrain, typed_config("sim"), rover, typed_config("sensors"))
    return world, handle, mujoco.MjData(world.model)


def drive_along(rover, data, path, cfg: ControllerConfig, duration_s):
    follower = PurePursuit(path, cfg)
    log = []
    for _ in range(int(duration_s / rover.world.model.opt.timestep)):
        x, y, yaw = rover.pose_xy_yaw(data)
        command = follower.command(x, y, yaw)
        rover.drive(data, command.speed_mps, command.yaw_rate_rps)
        mujoco.mj_step(rover.world.model, data)
        log.append((data.time, *rover.pose_xy_yaw(data), rover.forward_speed_mps(data), rover.tilt_deg(data)))
        if command.done:
            break
    return follower, np.array(log)


def test_rover_at_rest_reads_mars_gravity_up():
    world, rover, data = flat_world()
    settle = rover.place(data, 0.0, 0.0, 0.4)
    assert settle.settled and settle.tilt_deg < 0.5
    imu = Imu(world, typed_config("sensors").imu, np.random.default_rng(0))
    samples = []
    for _ in range(200):  # one second at 200 Hz
        mujoco.mj_step(world.model, data)
        samples.append(imu.sample(data))
    force = np.array([s.specific_force_mps2 for s in samples]).mean(axis=0)
    rate = np.array([s.angular_rate_rps for s in samples]).mean(axis=0)
    assert np.linalg.norm(force) == pytest.approx(G_MARS, rel=0.01)
    assert force[2] > 0.999 * np.linalg.norm(force)  # +g along the IMU's up axis
    assert np.linalg.norm(rate) < 0.005


def test_rover_drives_at_the_commanded_speed_on_flat_ground():
    world, rover, data = flat_world()
    rover.place(data, -5.0, 0.0, 0.0)
    cfg = dataclasses.replace(typed_config("rover").controller, speed_mps=0.6)
    _, log = drive_along(rover, data, np.array([[-5.0, 0.0], [6.0, 0.0]]), cfg, duration_s=8.0)
    t, x = log[:, 0], log[:, 1]
    later = t > t[0] + 2.0  # after the start-up transient
    speed = np.diff(x[later]) / np.diff(t[later])  # ground-truth speed from positions
    assert speed.mean() == pytest.approx(0.6, rel=0.05)
    assert np.abs(speed - 0.6).max() < 0.05
    assert np.abs(log[:, 2]).max() < 0.05  # stays on the line


def test_pure_pursuit_follows_a_turn_to_the_end():
    world, rover, data = flat_world(width_m=12.0, height_m=12.0)
    path = np.array([[-4.0, -4.0], [2.0, -4.0], [2.0, 3.0]])
    rover.place(data, -4.0, -4.0, 0.0)
    follower, log = drive_along(rover, data, path, typed_config("rover").controller, duration_s=40.0)
    assert follower.progress_m > follower.length_m - 0.5
    assert np.hypot(log[-1, 1] - 2.0, log[-1, 2] - 3.0) < 0.35
    # Cross-track error: distance of each pose to the polyline.
    xy = log[:, 1:3]
    to_first = np.abs(xy[:, 1] + 4.0) * (xy[:, 0] <= 2.0) + 1e9 * (xy[:, 0] > 2.0)
    to_second = np.abs(xy[:, 0] - 2.0) * (xy[:, 1] >= -4.0) + 1e9 * (xy[:, 1] < -4.0)
    assert np.minimum(to_first, to_second).max() < 0.5


def test_wheel_speeds_follow_the_differential_drive_formula():
    world, rover, _ = flat_world(width_m=4.0, height_m=4.0)
    cfg = rover.cfg
    half_track = cfg.wheels.track_m * cfg.controller.track_scale / 2  # 0.7 * 4.5 / 2 = 1.575 m
    left, right = rover.wheel_speeds_radps(0.6, 0.5)
    assert left == pytest.approx((0.6 - 0.5 * half_track) / 0.15)  # -1.25 rad/s
    assert right == pytest.approx((0.6 + 0.5 * half_track) / 0.15)  # 9.25 rad/s
    assert rover.wheel_speeds_radps(0.6, 0.0) == pytest.approx((4.0, 4.0))


def test_pure_pursuit_curvature_by_hand():
    cfg = typed_config("rover.controller", speed_mps=0.5, lookahead_m=2.0, max_yaw_rate_rps=10.0)
    straight = PurePursuit(np.array([[0.0, 0.0], [10.0, 0.0]]), cfg)
    assert straight.command(0.0, 0.0, 0.0).yaw_rate_rps == pytest.approx(0.0)
    # Rover 1 m left of the line, heading along it: lookahead point (2, 0) is at
    # ahead = 2, left = -1, so curvature = 2 * (-1) / (2^2 + 1^2) = -0.4 1/m.
    offset = PurePursuit(np.array([[0.0, 0.0], [10.0, 0.0]]), cfg)
    assert offset.command(0.0, 1.0, 0.0).yaw_rate_rps == pytest.approx(0.5 * -0.4)
    with pytest.raises(WorldInputError):
        PurePursuit(np.array([[0.0, 0.0]]), cfg)


def test_rover_neither_flips_nor_sinks_on_bumpy_rocky_ground():
    rng = np.random.default_rng(3)
    rows, cols = 160, 320  # 8 m x 16 m
    y, x = np.mgrid[0:rows, 0:cols] * RES_M
    elevation = (
        0.15 * np.sin(x / 0.9) * np.cos(y / 1.1)
        + 0.04 * np.sin(6 * x + 4 * y)
        + 0.01 * rng.standard_normal((rows, cols))
    ).astype(np.float32)
    rocks = np.array([[-2.0, 1.2, 0.7, 0.3], [1.5, -1.3, 0.8, 0.35], [4.0, 0.9, 0.6, 0.25]])
    terrain = terrain_from_elevation("bumpy", elevation, RES_M, rocks=rocks)
    world, rover = build_rover_world(terrain, typed_config("sim"), typed_config("rover"), typed_config("sensors"))
    data = mujoco.MjData(world.model)
    rover.place(data, -6.0, 0.0, 0.0)
    path = np.array([[-6.0, 0.0], [6.5, 0.0]])  # between the rocks, over the bumps
    follower, log = drive_along(rover, data, path, typed_config("rover").controller, duration_s=25.0)
    assert follower.progress_m > follower.length_m - 0.5  # it got through
    assert log[:, 5].max() < 30.0  # never close to tipping over
    # No sinking: base_link (wheel-centre height) stays about a wheel radius above the ground.
    base_z = []
    wheel = mujoco.mj_name2id(world.model, mujoco.mjtObj.mjOBJ_BODY, "wheel_front_left")
    for _ in range(400):
        rover.drive(data, 0.3, 0.0)
        mujoco.mj_step(world.model, data)
        x_w, y_w, z_w = data.xpos[wheel]
        base_z.append(z_w - float(world.surface.height_m(x_w, y_w)))
    base_z = np.array(base_z)
    radius = rover.cfg.wheels.radius_m
    assert base_z.min() > 0.75 * radius
    assert np.median(base_z) < 1.5 * radius


def test_start_off_the_map_is_refused():
    world, rover, data = flat_world(width_m=4.0, height_m=4.0)
    with pytest.raises(ValueError, match="off the terrain"):
        rover.place(data, 1.9, 0.0, 0.0)


# ---- suspension ---------------------------------------------------------------------


def test_spring_constants_from_frequency_and_damping_ratio():
    from marstrav.sim.rover import spring_constants

    # worked by hand: k = 7.5 (2 pi 2.5)^2 = 1850.6 N/m; c = 2 0.5 sqrt(1850.6 7.5) = 117.8 N s/m
    k, c = spring_constants(7.5, 2.5, 0.5)
    assert k == pytest.approx(1850.55, rel=1e-4)
    assert c == pytest.approx(117.81, rel=1e-4)


def sprung_rover(**suspension):
    from marstrav.configs.sim import SuspensionConfig

    sus = {"enabled": True, "frequency_hz": 2.5, "damping_ratio": 0.5, "travel_m": 0.05, **suspension}
    return dataclasses.replace(rigid_rover(), suspension=SuspensionConfig(**sus))


def suspension_q(world, data):
    from marstrav.sim.rover import WHEELS

    model = world.model
    return np.array([data.qpos[model.jnt_qposadr[model.joint(f"suspension_{w}").id]] for w in WHEELS])


def rigid_rover():
    from marstrav.configs.sim import PivotConfig

    return dataclasses.replace(typed_config("rover"), pivot=PivotConfig(enabled=False))


def test_the_default_rover_has_rigid_wheels_and_a_front_axle_pivot():
    world, rover, data = flat_world()
    names = {world.model.joint(i).name for i in range(world.model.njnt)}
    assert not any(n.startswith("suspension_") for n in names)
    assert "front_axle_roll" in names
    assert world.model.nq == 7 + 1 + 4  # the free joint, the axle's hinge and four wheel hinges
    assert rover.place(data, 0.0, 0.0, 0.0).settled


def test_without_the_pivot_the_rover_is_one_rigid_body_on_four_wheel_hinges():
    world, rover, data = flat_world(rover=rigid_rover())
    assert world.model.nq == 7 + 4
    assert rover.place(data, 0.0, 0.0, 0.0).settled


def test_a_sprung_rover_rests_at_its_nominal_wheel_offsets():
    # the springs are preloaded by a quarter of the chassis weight, so on flat ground the
    # hubs sit at q = 0 (the rigid rover's geometry) once the rover has settled
    world, rover, data = flat_world(rover=sprung_rover())
    settle = rover.place(data, 0.0, 0.0, 0.0)
    for _ in range(400):
        mujoco.mj_step(world.model, data)
    assert settle.settled and settle.tilt_deg < 0.5
    assert np.abs(suspension_q(world, data)).max() < 1e-3


def test_a_sprung_rover_oscillates_at_its_natural_frequency():
    # dropped from 3 cm above its rest height with light damping, the chassis bounces at
    # about frequency_hz (the wheels' own contact stiffness adds a little)
    world, rover, data = flat_world(rover=sprung_rover(frequency_hz=2.0, damping_ratio=0.05))
    rover.place(data, 0.0, 0.0, 0.0)
    for _ in range(400):
        mujoco.mj_step(world.model, data)
    data.qpos[rover.qpos_adr + 2] += 0.03
    z = []
    for _ in range(int(3.0 / world.model.opt.timestep)):
        mujoco.mj_step(world.model, data)
        z.append(data.qpos[rover.qpos_adr + 2])
    z = np.array(z) - np.mean(z)
    crossings = np.flatnonzero(np.diff(np.sign(z)) > 0)
    frequency_hz = (len(crossings) - 1) / ((crossings[-1] - crossings[0]) * world.model.opt.timestep)
    assert frequency_hz == pytest.approx(2.0, rel=0.15), frequency_hz


def test_suspension_settings_must_be_positive():
    from marstrav.config_types import to_typed
    from marstrav.configs.sim import RoverConfig
    from marstrav.errors import ConfigError

    rover = dataclasses.asdict(rigid_rover())
    rover["suspension"] = {"enabled": True, "frequency_hz": 2.5, "damping_ratio": 0.0, "travel_m": 0.05}
    with pytest.raises(ConfigError, match="rover.suspension.damping_ratio"):
        to_typed(rover, RoverConfig, "rover")


# ---- oscillating front axle ---------------------------------------------------------


def pivoted_rover(**pivot):
    from marstrav.configs.sim import PivotConfig

    return dataclasses.replace(typed_config("rover"), pivot=PivotConfig(**{"enabled": True, **pivot}))


def saddle_world(rover, twist_per_m2=0.2):
    # z = k x y: at the wheels (+-0.25, +-0.35) m the ground is +-0.0875 k, so the four
    # contacts lie 4 x 0.0875 k = 0.35 k (7 cm at k = 0.2) off one plane
    rows, cols = int(6.0 / RES_M), int(8.0 / RES_M)
    x = (np.arange(cols) - (cols - 1) / 2) * RES_M
    y = (np.arange(rows) - (rows - 1) / 2) * RES_M
    z = twist_per_m2 * y[:, None] * x[None, :]
    terrain = terrain_from_elevation("saddle", z.astype(np.float32), RES_M)
    world, handle = build_rover_world(terrain, typed_config("sim"), rover, typed_config("sensors"))
    return world, handle, mujoco.MjData(world.model)


def wheels_touching(world, data) -> int:
    from marstrav.sim.rover import WHEELS

    wheels = {world.model.geom(f"wheel_{w}").id for w in WHEELS}
    return len({g for c in data.contact[: data.ncon] for g in (c.geom1, c.geom2) if g in wheels})


def test_a_pivoted_front_axle_keeps_four_wheels_on_twisted_ground():
    # A rigid rover cannot touch all four contacts (on this symmetric saddle it balances
    # on the high diagonal pair, FL and RR). With the pivot the chassis rests
    # on the rear wheels and the axle's centre, and the axle rolls against the chassis by
    # the difference of the two axles' cross slopes: 0.35 k / track = 0.07 / 0.7 = 0.1 rad.
    world, rover, data = saddle_world(rigid_rover())
    rover.place(data, 0.0, 0.0, 0.0)
    for _ in range(400):
        mujoco.mj_step(world.model, data)
    assert wheels_touching(world, data) < 4

    world, rover, data = saddle_world(pivoted_rover())
    assert rover.place(data, 0.0, 0.0, 0.0).settled
    for _ in range(400):
        mujoco.mj_step(world.model, data)
    assert wheels_touching(world, data) == 4
    roll_rad = data.qpos[world.model.jnt_qposadr[world.model.joint("front_axle_roll").id]]
    assert abs(roll_rad) == pytest.approx(0.1, rel=0.1), roll_rad


def test_a_pivoted_rover_drives_straight_at_the_commanded_speed():
    world, rover, data = flat_world(rover=pivoted_rover())
    rover.place(data, -4.0, 0.0, 0.0)
    cfg = dataclasses.replace(typed_config("rover").controller, speed_mps=0.6)
    _, log = drive_along(rover, data, np.array([[-4.0, 0.0], [4.0, 0.0]]), cfg, 6.0)
    assert np.median(log[len(log) // 2 :, 4]) == pytest.approx(0.6, rel=0.05)
    assert np.abs(log[:, 2]).max() < 0.05  # y stays on the line


@pytest.mark.parametrize(
    ("pivot", "suspension", "key"),
    [
        ({"enabled": True, "range_deg": 0.0, "damping_nms": 0.5}, {"enabled": False}, "rover.pivot.range_deg"),
        ({"enabled": True, "range_deg": 15.0, "damping_nms": -1.0}, {"enabled": False}, "rover.pivot.damping_nms"),
        ({"enabled": True, "range_deg": 15.0, "damping_nms": 0.5}, {"enabled": True}, "rover.pivot.enabled"),
    ],
)
def test_bad_pivot_settings_name_their_key(pivot, suspension, key):
    from marstrav.config_types import to_typed
    from marstrav.configs.sim import RoverConfig
    from marstrav.errors import ConfigError

    rover = dataclasses.asdict(typed_config("rover"))
    rover["pivot"] = pivot
    rover["suspension"] = {**rover["suspension"], **suspension}
    with pytest.raises(ConfigError, match=key):
        to_typed(rover, RoverConfig, "rover")
