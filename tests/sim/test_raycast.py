"""The Embree backend casts the same rays to the same hits as MuJoCo's mj_multiRay."""

import mujoco
import numpy as np
import pytest

from marstrav.sim.raycast import Raycaster, ray_mesh_world
from marstrav.sim.sensors import LidarPattern
from marstrav.testing.config import typed_config

from .test_sensors import bumps, make_world


@pytest.fixture(scope="module")
def rocky_bumps():
    # rocks on bumpy ground, the rover at the centre: rays hit ground, rocks and sky
    rocks = np.array([[1.5, 0.5, 0.6, 0.35], [-2.0, 1.0, 0.8, 0.4], [0.5, -2.5, 0.5, 0.25]])
    world, rover, data = make_world(bumps(), rocks)
    rover.place(data, 0.0, 0.0, 0.3)
    mujoco.mj_forward(world.model, data)
    return world, data


def lidar_rays(world, data, count=20_000):
    pattern = LidarPattern(typed_config("sensors").lidar)
    site = mujoco.mj_name2id(world.model, mujoco.mjtObj.mjOBJ_SITE, "lidar_link")
    rotation = data.site_xmat[site].reshape(3, 3)
    return data.site_xpos[site].copy(), pattern.directions(0, count) @ rotation.T


def test_embree_and_mujoco_hit_the_same_geometry_at_the_same_distance(rocky_bumps):
    world, data = rocky_bumps
    origin, dirs = lidar_rays(world, data)
    d_mj, n_mj = Raycaster(world, 8.0, "mujoco").cast(data, origin, dirs)
    d_eb, n_eb = Raycaster(world, 8.0, "embree").cast(data, origin, dirs)
    hit_mj, hit_eb = d_mj >= 0, d_eb >= 0
    assert 0.05 < hit_mj.mean() < 0.95  # the 12 m world is hit and missed (range cut at 8 m)
    # same rays hit; a ray grazing the range limit may differ by float32 rounding only
    differ = hit_mj != hit_eb
    assert differ.sum() <= 2 and np.all(np.abs(np.maximum(d_mj, d_eb)[differ] - 8.0) < 1e-3)
    both = hit_mj & hit_eb
    np.testing.assert_allclose(d_eb[both], d_mj[both], atol=1e-4)
    # the normals agree up to sign (triangle winding); intensity uses |cos|
    cos = np.abs(np.einsum("ij,ij->i", n_eb[both], n_mj[both]))
    assert np.quantile(cos, 0.01) > 0.999


def test_rock_hits_come_from_the_rocks(rocky_bumps):
    world, data = rocky_bumps
    origin, dirs = lidar_rays(world, data)
    d_eb, _ = Raycaster(world, 8.0, "embree").cast(data, origin, dirs)
    ground_only, _ = Raycaster(world, 8.0, "embree")._embree_ground(data, origin, dirs)
    # a rock in front of the ground shortens some rays, never lengthens one
    shorter = (d_eb >= 0) & ((ground_only < 0) | (d_eb < ground_only - 1e-6))
    assert shorter.sum() > 50
    assert np.all(d_eb[ground_only >= 0] <= ground_only[ground_only >= 0] + 1e-9)


def test_ray_mesh_in_world_coordinates_lies_on_the_terrain(rocky_bumps):
    world, data = rocky_bumps
    vertices, faces = ray_mesh_world(world, data)
    assert faces.shape[1] == 3 and faces.max() < len(vertices)
    sample = vertices[:: max(1, len(vertices) // 500)]
    np.testing.assert_allclose(sample[:, 2], world.surface.height_m(sample[:, 0], sample[:, 1]), atol=1e-4)


def test_unknown_backend_is_refused(rocky_bumps):
    with pytest.raises(ValueError, match="ray backend 'optix'"):
        Raycaster(rocky_bumps[0], 8.0, "optix")
