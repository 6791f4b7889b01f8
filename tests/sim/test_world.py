"""The MuJoCo world from a terrain product: inputs, ray twin, ground heights, texture."""

import mujoco
import numpy as np
import pytest

from marstrav.config_types import to_typed
from marstrav.errors import ConfigError
from marstrav.sim.world import GeomGroup, WorldConfig, build_world, rock_centre_z_m
from marstrav.testing.config import typed_config
from marstrav.testing.terrain import terrain_from_elevation

RES_M = 0.05


def bumpy_elevation(rows: int = 120, cols: int = 140, seed: int = 0) -> np.ndarray:
    """Rolling ground with 5 cm bumps and 1 cm roughness, row 0 north."""
    rng = np.random.default_rng(seed)
    y, x = np.mgrid[0:rows, 0:cols] * RES_M
    z = (
        0.25 * np.sin(x / 1.3) * np.cos(y / 0.9)
        + 0.05 * np.sin(7 * x + 5 * y)
        + 0.01 * rng.standard_normal((rows, cols))
    )
    return z.astype(np.float32)


def test_mars_gravity_and_timestep_come_from_config():
    world = build_world(
        terrain_from_elevation("flat", np.zeros((20, 20)), RES_M),
        typed_config("sim", timestep_s=0.004, gravity_mps2=3.7),
    )
    assert world.model.opt.timestep == pytest.approx(0.004)
    np.testing.assert_allclose(world.model.opt.gravity, [0, 0, -3.7])
    assert typed_config("sim").gravity_mps2 == pytest.approx(3.72076)


@pytest.mark.parametrize(
    "elevation, texture, rocks, cause",
    [
        (np.full((10, 10), np.nan), None, None, "no finite value"),
        (np.zeros(10), np.zeros((10, 3), np.uint8), None, "2-D grid"),
        (np.zeros((10, 10)), np.zeros((10, 9, 3), np.uint8), None, "texture_rgb must have shape"),
        (np.zeros((10, 10)), None, np.zeros((2, 3)), "rocks must be (n, 4)"),
        (np.zeros((10, 10)), None, np.array([[0.0, 0.0, -1.0, 0.2]]), "positive diameter"),
    ],
)
def test_bad_terrain_input_names_the_cause(elevation, texture, rocks, cause):
    terrain = terrain_from_elevation("bad", elevation, RES_M, rocks=rocks, texture_rgb=texture)
    with pytest.raises(ValueError, match="bad.*" + cause.replace("(", r"\(").replace(")", r"\)")):
        build_world(terrain, typed_config("sim"))


def test_unknown_config_key_is_refused():
    with pytest.raises(ConfigError, match=r"^sim\.timestep: Key 'timestep' not in 'WorldConfig'$"):
        to_typed({"timestep": 0.01}, WorldConfig, "sim")
    with pytest.raises(ConfigError, match=r"^sim\.contact\.frction: Key 'frction' not in 'ContactConfig'$"):
        to_typed({"contact": {"frction": [1, 0, 0]}}, WorldConfig, "sim")
    assert typed_config("sim", "sim.contact.friction=[0.8,0.01,0.001]").contact.friction == (0.8, 0.01, 0.001)
    with pytest.raises(ConfigError, match=r"^conf/: sim\.contact\.friction: needs 3 values, got 2"):
        typed_config("sim", "sim.contact.friction=[0.8,0.01]")


def test_nan_holes_take_the_nearest_height():
    elevation = np.zeros((30, 30), np.float32)
    elevation[:, 15:] = 1.0
    elevation[10:13, 20:23] = np.nan  # a hole inside the high half
    world = build_world(terrain_from_elevation("holes", elevation, RES_M), typed_config("sim"))
    x = (21 + 0.5 - 15) * RES_M  # cell centre of column 21, row 11 (product convention)
    y = (15 - 11 - 0.5) * RES_M
    assert world.surface.height_m(x, y) == pytest.approx(1.0)


def _cast(world, data, origin, dirs, groups):
    mask = np.zeros(mujoco.mjNGROUP, np.uint8)
    mask[list(groups)] = 1
    dist = np.empty(len(dirs))
    geom = np.empty(len(dirs), np.int32)
    mujoco.mj_multiRay(
        world.model, data, origin, np.ascontiguousarray(dirs).ravel(), mask, 1, -1, geom, dist, None, len(dirs), 100.0
    )
    return dist


def test_ray_mesh_twin_hits_where_the_contact_hfield_is():
    world = build_world(terrain_from_elevation("bumpy", bumpy_elevation(), RES_M), typed_config("sim"))
    data = mujoco.MjData(world.model)
    mujoco.mj_forward(world.model, data)
    rng = np.random.default_rng(1)
    elevation = np.radians(rng.uniform(-60, -3, 3000))
    azimuth = rng.uniform(-np.pi, np.pi, 3000)
    dirs = np.stack([np.cos(elevation) * np.cos(azimuth), np.cos(elevation) * np.sin(azimuth), np.sin(elevation)], 1)
    origin = np.array([0.3, -0.2, 0.8])
    mesh = _cast(world, data, origin, dirs, [GeomGroup.RAY_TERRAIN])
    hfield = _cast(world, data, origin, dirs, [GeomGroup.CONTACT_GROUND])
    both = (mesh > 0) & (hfield > 0)
    assert both.mean() > 0.8  # most rays land on this 7 m x 6 m patch
    assert np.array_equal(mesh > 0, hfield > 0)
    assert np.abs(mesh[both] - hfield[both]).max() < 0.003


def test_surface_height_is_the_ray_mesh_height():
    world = build_world(terrain_from_elevation("bumpy", bumpy_elevation(), RES_M), typed_config("sim"))
    data = mujoco.MjData(world.model)
    mujoco.mj_forward(world.model, data)
    rng = np.random.default_rng(2)
    hx, hy = world.surface.half_size_m
    xy = np.c_[rng.uniform(-hx, hx, 200), rng.uniform(-hy, hy, 200)]
    for x, y in xy:
        dist = mujoco.mj_ray(
            world.model,
            data,
            np.array([x, y, 5.0]),
            np.array([0, 0, -1.0]),
            world.ray_geomgroup,
            1,
            -1,
            np.zeros(1, np.int32),
            None,
        )
        assert 5.0 - dist == pytest.approx(float(world.surface.height_m(x, y)), abs=1e-4)


def test_rocks_stand_on_the_ground_and_block_rays():
    rocks = np.array([[1.0, 0.5, 0.8, 0.4], [-1.5, -0.5, 1.2, 0.5]])
    world = build_world(terrain_from_elevation("rocky", bumpy_elevation(), RES_M, rocks=rocks), typed_config("sim"))
    data = mujoco.MjData(world.model)
    mujoco.mj_forward(world.model, data)
    assert len(world.rock_geom_ids) == 2
    ground_z = rock_centre_z_m(world.surface, rocks)
    for (x, y, _, height), gid, z in zip(rocks, world.rock_geom_ids, ground_z):
        np.testing.assert_allclose(data.geom_xpos[gid], [x, y, z], atol=1e-9)
        dist = mujoco.mj_ray(
            world.model,
            data,
            np.array([x, y, 5.0]),
            np.array([0, 0, -1.0]),
            world.ray_geomgroup,
            1,
            -1,
            np.zeros(1, np.int32),
            None,
        )
        top = 5.0 - dist
        assert top == pytest.approx(z + height, abs=1e-6)
        assert top > world.surface.height_m(x, y) + 0.8 * height  # it stands out of the ground
        assert world.model.geom_contype[gid] == 1  # the rover collides with it


def test_multiray_culling_agrees_with_single_rays():
    """mj_multiRay culls bodies by bounding volumes; the layout must keep it exact."""
    rng = np.random.default_rng(4)
    rocks = np.c_[
        rng.uniform(-3, 3, 12), rng.uniform(-2.5, 2.5, 12), rng.uniform(0.3, 0.9, 12), rng.uniform(0.15, 0.4, 12)
    ]
    world = build_world(
        terrain_from_elevation("rocky", bumpy_elevation(), RES_M, rocks=rocks), typed_config("sim", rock_cell_m=2.0)
    )  # several rock bodies
    data = mujoco.MjData(world.model)
    mujoco.mj_forward(world.model, data)
    elevation = np.radians(rng.uniform(-50, 10, 2000))
    azimuth = rng.uniform(-np.pi, np.pi, 2000)
    dirs = np.stack([np.cos(elevation) * np.cos(azimuth), np.cos(elevation) * np.sin(azimuth), np.sin(elevation)], 1)
    origin = np.array([-0.4, 0.3, 0.7])
    multi = _cast(world, data, origin, dirs, [GeomGroup.RAY_TERRAIN, GeomGroup.ROCKS])
    single, hit_geom = [], []
    for d in dirs:  # mj_ray tests every geom: no culling
        geom = np.zeros(1, np.int32)
        single.append(mujoco.mj_ray(world.model, data, origin, d, world.ray_geomgroup, 1, -1, geom, None))
        hit_geom.append(geom[0])
    np.testing.assert_allclose(multi, single, atol=1e-9)
    assert np.isin(hit_geom, world.rock_geom_ids).sum() > 50  # the rays do meet rocks


def _top_down_image(world, height_m: float, size_px: int = 120) -> np.ndarray:
    data = mujoco.MjData(world.model)
    mujoco.mj_forward(world.model, data)
    renderer = mujoco.Renderer(world.model, size_px, size_px)
    try:
        option = mujoco.MjvOption()
        camera = mujoco.MjvCamera()
        camera.type = mujoco.mjtCamera.mjCAMERA_FREE
        camera.lookat[:] = [0, 0, 0]
        camera.distance, camera.azimuth, camera.elevation = height_m, 90.0, -90.0  # image up = north
        renderer.update_scene(data, camera=camera, scene_option=option)
        return renderer.render()
    finally:
        renderer.close()


def test_texture_lies_north_up_east_right():
    elevation = np.zeros((100, 100), np.float32)
    texture = np.full((100, 100, 3), 90, np.uint8)
    texture[:50, 50:] = [220, 30, 30]  # north-east quadrant red (row 0 north, column 0 west)
    world = build_world(terrain_from_elevation("tex", elevation, RES_M, texture_rgb=texture), typed_config("sim"))
    image = _top_down_image(world, height_m=8.0)
    red = (image[..., 0] > 150) & (image[..., 1] < 90)
    # The 5 m square fills the middle ~74 % of the view; look inside it, off the edges.
    size = image.shape[0]
    north, south = (int(0.2 * size), int(0.45 * size)), (int(0.55 * size), int(0.8 * size))
    west, east = north, south
    fraction = {(r, c): red[r[0] : r[1], c[0] : c[1]].mean() for r in (north, south) for c in (west, east)}
    # Image row 0 is north and column 0 west: red fills the upper-right quadrant only.
    assert fraction.pop((north, east)) > 0.95
    assert max(fraction.values()) < 0.02


def test_conf_files_build_the_sim_configs():
    from marstrav.sim.rover import RoverConfig
    from marstrav.sim.sensors import SensorsConfig

    for cls, group in ((WorldConfig, "sim"), (RoverConfig, "rover"), (SensorsConfig, "sensors")):
        assert isinstance(typed_config(group), cls), group
    assert typed_config("rover").wheels.friction == (1.5, 0.005, 0.0001)
    assert typed_config("sensors").lidar.extrinsic.rpy_deg == (0.0, 15.0, 0.0)
