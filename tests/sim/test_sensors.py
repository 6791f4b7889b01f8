"""Sensors: LiDAR geometry and timing, camera projection, IMU noise, rates and seeds."""

import dataclasses

import mujoco
import numpy as np
import pytest

from marstrav.sim.rover import build_rover_world
from marstrav.sim.sensors import (
    Extrinsic,
    Imu,
    Lidar,
    LidarPattern,
    RgbCamera,
    SensorSuite,
    camera_matrix,
    state_time_s,
)
from marstrav.sim.world import GeomGroup
from marstrav.testing.config import typed_config
from marstrav.testing.terrain import terrain_from_elevation

RES_M = 0.05


def make_world(elevation, rocks=None, sensors=typed_config("sensors")):
    terrain = terrain_from_elevation("test", np.asarray(elevation, np.float32), RES_M, rocks=rocks)
    world, rover = build_rover_world(terrain, typed_config("sim"), typed_config("rover"), sensors)
    return world, rover, mujoco.MjData(world.model)


def bumps(rows=240, cols=240, seed=0):
    rng = np.random.default_rng(seed)
    y, x = np.mgrid[0:rows, 0:cols] * RES_M
    return (
        0.12 * np.sin(x / 0.7) * np.cos(y / 0.6)
        + 0.05 * np.sin(5 * x - 3 * y)
        + 0.005 * rng.standard_normal((rows, cols))
    )


def bowl(size=240, flat_radius_m=1.5, steepness=1.0):
    """Flat floor, steep walls: rays in every direction of the FoV hit within 6 m."""
    y, x = (np.mgrid[0:size, 0:size] - (size - 1) / 2) * RES_M
    return steepness * np.maximum(np.hypot(x, y) - flat_radius_m, 0.0) ** 2


def collect_scan(lidar, world, rover, data, speed_mps=0.0, keep_poses=False):
    """Step until the LiDAR completes a scan; optionally log the sensor pose of each slice."""
    poses = []
    for _ in range(1000):
        rover.drive(data, speed_mps, 0.0)
        mujoco.mj_step(world.model, data)
        t = state_time_s(world.model, data)
        if lidar.due(t):
            if keep_poses:
                poses.append(
                    (t, data.site_xpos[lidar.site_id].copy(), data.site_xmat[lidar.site_id].reshape(3, 3).copy())
                )
            scan = lidar.sample(data)
            if scan is not None:
                return (scan, poses) if keep_poses else scan
    raise AssertionError("no LiDAR scan completed")


def lidar_config(**changes):
    return dataclasses.replace(typed_config("sensors.lidar", points_per_s=40_000.0), **changes)


def test_lidar_points_stay_inside_the_field_of_view_and_range():
    rocks = np.array([[1.0, 0.5, 0.5, 0.3]])
    world, rover, data = make_world(bowl(), rocks)
    rover.place(data, 0.0, 0.0, 0.3)
    cfg = lidar_config(range_max_m=5.0)  # a short range so the cut is exercised on a 12 m world
    scan = collect_scan(Lidar(world, cfg, np.random.default_rng(0)), world, rover, data)
    points = scan.points_m.astype(float)
    rng_m = np.linalg.norm(points, axis=1)
    elevation = np.degrees(np.arcsin(points[:, 2] / rng_m))
    assert len(points) > 2000
    assert elevation.min() >= cfg.elevation_min_deg - 1e-3 and elevation.max() <= cfg.elevation_max_deg + 1e-3
    noise = 5 * cfg.range_noise_std_m
    assert rng_m.min() >= cfg.range_min_m - noise and rng_m.max() <= cfg.range_max_m + noise
    assert rng_m.max() > cfg.range_max_m - 0.5  # the range limit is reached, so it is what cut
    assert elevation.min() < cfg.elevation_min_deg + 2 and elevation.max() > 20  # the FoV is used


def test_lidar_hits_a_plane_at_its_height():
    height_m = 0.7
    world, rover, data = make_world(np.full((240, 240), height_m))
    rover.place(data, 0.0, 0.0, 0.0)
    lidar = Lidar(world, lidar_config(), np.random.default_rng(0))
    scan = collect_scan(lidar, world, rover, data)
    origin = data.site_xpos[lidar.site_id]
    rotation = data.site_xmat[lidar.site_id].reshape(3, 3)
    z = (scan.points_m.astype(float) @ rotation.T + origin)[:, 2]
    assert len(z) > 200
    assert np.median(np.abs(z - height_m)) < 0.02  # range noise 2 cm along mostly slanted rays
    assert np.abs(z - height_m).max() < 0.1


def test_lidar_intensity_follows_ground_brightness():
    texture = np.full((240, 240, 3), 40, np.uint8)
    texture[:120] = 220  # north half bright; the rover looks east, so both halves are seen alike
    terrain = terrain_from_elevation("halves", np.zeros((240, 240), np.float32), RES_M, texture_rgb=texture)
    world, rover = build_rover_world(terrain, typed_config("sim"), typed_config("rover"), typed_config("sensors"))
    data = mujoco.MjData(world.model)
    rover.place(data, 0.0, 0.0, 0.0)
    lidar = Lidar(world, lidar_config(), np.random.default_rng(0))
    scan = collect_scan(lidar, world, rover, data)
    y = (scan.points_m.astype(float) @ data.site_xmat[lidar.site_id].reshape(3, 3).T + data.site_xpos[lidar.site_id])[
        :, 1
    ]
    north, south = scan.intensity[y > 0.1], scan.intensity[y < -0.1]
    assert min(len(north), len(south)) > 100
    assert scan.intensity.min() >= 0 and scan.intensity.max() <= 255
    assert np.median(north) / np.median(south) == pytest.approx(220 / 40, rel=0.3)


def test_lidar_never_sees_the_rover():
    # A LiDAR low at the front, looking back over the chassis: its rays would hit the rover.
    behind = lidar_config(extrinsic=Extrinsic((0.45, 0.0, 0.12), (0.0, 0.0, 180.0)))
    sensors = dataclasses.replace(typed_config("sensors"), lidar=behind)
    world, rover, data = make_world(np.zeros((240, 240)), sensors=sensors)
    rover.place(data, 0.0, 0.0, 0.0)
    lidar = Lidar(world, behind, np.random.default_rng(0))
    dirs_world = lidar.pattern.directions(0, 2000) @ data.site_xmat[lidar.site_id].reshape(3, 3).T
    with_rover = world.ray_geomgroup.copy()
    with_rover[GeomGroup.ROVER] = 1
    geom = np.empty(2000, np.int32)
    mujoco.mj_multiRay(
        world.model,
        data,
        data.site_xpos[lidar.site_id].copy(),
        dirs_world.ravel(),
        with_rover,
        1,
        -1,
        geom,
        np.empty(2000),
        None,
        2000,
        70.0,
    )
    rover_geoms = np.flatnonzero(world.model.geom_group == GeomGroup.ROVER)
    assert np.isin(geom, rover_geoms).sum() > 100  # the test geometry does point rays at the rover
    scan = collect_scan(lidar, world, rover, data)
    base_from_lidar = Extrinsic((0.45, 0.0, 0.12), (0.0, 0.0, 180.0))
    in_base = scan.points_m.astype(float) @ base_from_lidar.rotation().T + base_from_lidar.xyz_m
    chassis = typed_config("rover").chassis
    inside = (
        (np.abs(in_base[:, 0]) < chassis.length_m / 2 + 0.05) & (np.abs(in_base[:, 1]) < 0.6) & (in_base[:, 2] > -0.1)
    )
    assert len(in_base) > 100 and not inside.any()


def test_lidar_point_times_increase_and_span_one_scan_period():
    world, rover, data = make_world(bowl())
    rover.place(data, 0.0, 0.0, 0.0)
    cfg = lidar_config()
    lidar = Lidar(world, cfg, np.random.default_rng(0))
    first = collect_scan(lidar, world, rover, data)
    scan = collect_scan(lidar, world, rover, data)
    period = 1.0 / cfg.rate_hz
    offsets = scan.time_offset_s.astype(float)
    assert len(offsets) > 0.9 * scan.rays_cast  # the bowl catches nearly every ray
    assert np.all(np.diff(offsets) > 0)
    assert offsets.min() >= 0 and offsets.max() < period
    assert offsets.max() - offsets.min() > 0.95 * period
    assert scan.stamp_s - first.stamp_s == pytest.approx(period, abs=1e-6)


def test_lidar_sweep_shows_the_rover_moving():
    world, rover, data = make_world(bumps(rows=200, cols=400))
    rover.place(data, -7.0, 0.0, 0.0)
    lidar = Lidar(world, lidar_config(range_noise_std_m=0.0), np.random.default_rng(0))
    collect_scan(lidar, world, rover, data, speed_mps=0.6)
    scan, poses = collect_scan(lidar, world, rover, data, speed_mps=0.6, keep_poses=True)
    offsets = scan.time_offset_s.astype(float)
    points = scan.points_m.astype(float)
    # A slice at time t casts the points scheduled in [t - slice/2, t + slice/2).
    slice_ends = np.array([p[0] for p in poses]) + lidar.cfg.slice_s / 2
    at = np.searchsorted(slice_ends, scan.stamp_s + offsets + 1e-9)
    start = int(at.min())
    # Each point placed with the sensor pose of its own time lies on the ground; placed with
    # the pose at the scan's start (the rover has moved since), the later points miss the bumps.
    own = np.array([poses[i][1] + poses[i][2] @ p for i, p in zip(at, points)])
    single = points @ poses[start][2].T + poses[start][1]
    error_own = np.abs(own[:, 2] - world.surface.height_m(own[:, 0], own[:, 1]))
    error_single = np.abs(single[:, 2] - world.surface.height_m(single[:, 0], single[:, 1]))
    late = offsets > np.median(offsets)
    assert np.median(error_own) < 0.001
    assert np.median(error_single[late]) > 3 * np.median(error_own[late])


def test_lidar_pattern_does_not_repeat_between_scans():
    pattern = LidarPattern(lidar_config())
    n = pattern.points_per_scan
    first, second = pattern.directions(0, n), pattern.directions(n, n)
    closest = np.max(first @ second.T, axis=1)  # cosine to the nearest direction of the next scan
    assert np.all(closest < 1 - 1e-9)
    az, el = pattern.angles_rad(0, n)
    assert np.all(np.diff(az) > 0)  # one turn per scan, in time order
    assert az.max() - az.min() > np.radians(359)


def test_camera_sees_terrain_and_a_rock_where_k_projects_it():
    flat = np.zeros((200, 240))
    rock = np.array([[3.0, 0.6, 0.6, 0.35]])
    images, poses = [], []
    for rocks in (None, rock):
        world, rover, data = make_world(flat, rocks)
        rover.place(data, 0.0, 0.0, 0.0)
        camera = RgbCamera(world, typed_config("sensors").camera)
        mujoco.mj_step(world.model, data)
        images.append(camera.sample(data).rgb.astype(int))
        site = mujoco.mj_name2id(world.model, mujoco.mjtObj.mjOBJ_SITE, "camera_link")
        poses.append((data.site_xpos[site].copy(), data.site_xmat[site].reshape(3, 3).copy()))
        camera.close()
    plain, with_rock = images
    assert plain.std() > 10  # sky, ground and its texture: not a uniform image
    assert np.abs(plain[:60].mean(axis=(0, 1)) - plain[-60:].mean(axis=(0, 1))).max() > 10  # sky vs ground
    changed = np.abs(with_rock - plain).sum(axis=2) > 30
    # Where K says the rock is: its centre and top, through the camera's optical frame.
    origin, link = poses[1]
    to_optical = np.array([[0.0, -1.0, 0.0], [0.0, 0.0, -1.0], [1.0, 0.0, 0.0]])  # link -> optical
    k = camera_matrix(typed_config("sensors").camera)
    z_rock = 0.0
    uv = []
    for point in ([3.0, 0.6, z_rock + 0.15], [3.0, 0.6, z_rock + 0.35]):
        p = to_optical @ link.T @ (np.array(point) - origin)
        uv.append(k @ (p / p[2]))
    (u_mid, v_mid, _), (_, v_top, _) = uv
    rows, cols = np.nonzero(changed)
    assert changed[int(round(v_mid)), int(round(u_mid))]
    assert abs(np.median(cols) - u_mid) < 6
    assert abs(rows.min() - v_top) < 6  # the rock's top edge is where its top projects


def test_imu_noise_matches_config_and_seed_repeats():
    world, rover, data = make_world(np.zeros((100, 100)))
    rover.place(data, 0.0, 0.0, 0.0)
    cfg = dataclasses.replace(typed_config("sensors").imu, accel_noise_std_mps2=0.05, gyro_noise_std_rps=0.01)
    runs = []
    for seed in (7, 7, 8):
        imu = Imu(world, cfg, np.random.default_rng(seed))
        runs.append(
            np.array(
                [np.r_[imu.sample(data).specific_force_mps2, imu.sample(data).angular_rate_rps] for _ in range(2000)]
            )
        )
    assert np.array_equal(runs[0], runs[1]) and not np.array_equal(runs[0], runs[2])
    std = runs[0].std(axis=0)
    np.testing.assert_allclose(std[:3], 0.05, rtol=0.1)
    np.testing.assert_allclose(std[3:], 0.01, rtol=0.1)


def test_sensors_sample_at_their_rates():
    sensors = typed_config("sensors")
    world, rover, data = make_world(np.zeros((120, 120)), sensors=sensors)
    rover.place(data, 0.0, 0.0, 0.0)
    suite = SensorSuite.create(world, sensors, seed=0)
    counts = {name: 0 for name in ("lidar", "camera", "imu", "ground_truth")}
    stamps = {name: [] for name in counts}
    try:
        for _ in range(int(2.0 / world.model.opt.timestep)):
            mujoco.mj_step(world.model, data)
            t = state_time_s(world.model, data)
            for name in counts:
                sensor = getattr(suite, name)
                if sensor.due(t):
                    out = sensor.sample(data)
                    if out is not None:
                        counts[name] += 1
                        stamps[name].append(out.stamp_s)
    finally:
        suite.close()
    assert counts["imu"] == 400 and counts["ground_truth"] == 100 and counts["camera"] == 10
    assert counts["lidar"] in (19, 20)  # the scan in progress at the end is not counted
    for name, values in stamps.items():
        assert np.all(np.diff(values) > 0), name
    np.testing.assert_allclose(np.diff(stamps["imu"]), 1 / 200, atol=1e-9)
