"""LiDAR ray casting against the static world: the ground mesh and the large rocks.

Two backends give the same hits (tests/sim/test_raycast.py checks it):

- ``mujoco``: ``mj_multiRay`` on the ray mesh twin of the DTM and the rock ellipsoids;
- ``embree`` (default): the same ray-mesh triangles, in world coordinates, in an Intel
  Embree BVH (embreex, trimesh's maintained binding). Rocks stay MuJoCo's analytic
  ellipsoids: a second Embree scene holds one box around each rock, and only the rays
  that reach a box before the ground go to ``mj_multiRay`` (rocks only). A box contains
  its rock, so a ray that misses the box or meets the ground first cannot hit the rock:
  the hits are exactly MuJoCo's. On the default 80 m terrain MuJoCo walks its mesh
  BVH at about 0.5 M rays/s per core, Embree at about 8 M (``benchmarks/simulate.py``).

The rover is never hit: it is in neither geom group. Distances beyond ``max_range_m``
are misses (-1), as ``mj_multiRay`` reports them.
"""

from __future__ import annotations

import logging

import mujoco
import numpy as np

from .world import GeomGroup, World

log = logging.getLogger(__name__)

BACKENDS = ("embree", "mujoco")


def ray_mesh_world(world: World, data: mujoco.MjData) -> tuple[np.ndarray, np.ndarray]:
    """(vertices (n, 3) float64 in world coordinates, faces (m, 3) int32) of the ray mesh.

    MuJoCo stores mesh vertices about the mesh's own centre and moves the geom instead,
    so the geom's pose in ``data`` maps them back.
    """
    model = world.model
    geom = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "ground_rays")
    mesh = model.geom_dataid[geom]
    vert0, nvert = model.mesh_vertadr[mesh], model.mesh_vertnum[mesh]
    face0, nface = model.mesh_faceadr[mesh], model.mesh_facenum[mesh]
    vertices = model.mesh_vert[vert0 : vert0 + nvert].astype(np.float64)
    rotation = data.geom_xmat[geom].reshape(3, 3)
    return vertices @ rotation.T + data.geom_xpos[geom], model.mesh_face[face0 : face0 + nface].astype(np.int32)


class Raycaster:
    """``cast(data, origin, dirs)`` -> (distance or -1, unit normal) per ray."""

    def __init__(self, world: World, max_range_m: float, backend: str = "embree"):
        if backend not in BACKENDS:
            raise ValueError(f"ray backend {backend!r}: expected one of {', '.join(BACKENDS)}")
        self.world, self.max_range_m, self.backend = world, float(max_range_m), backend
        self._mesh_and_rocks = world.ray_geomgroup  # a property that builds the mask: keep one
        self._rocks_only = np.zeros(mujoco.mjNGROUP, np.uint8)
        self._rocks_only[GeomGroup.ROCKS] = 1

    def cast(self, data: mujoco.MjData, origin: np.ndarray, dirs_world: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        if self.backend == "mujoco":
            return self._mujoco(data, origin, dirs_world, self._mesh_and_rocks)
        dist, normal = self._embree_ground(data, origin, dirs_world)
        box = self._embree_distance(self._scenes(data)[1], origin, dirs_world)
        candidate = np.flatnonzero((box >= 0) & ((dist < 0) | (box < dist)))
        if len(candidate):
            rock_dist, rock_normal = self._mujoco(data, origin, dirs_world[candidate], self._rocks_only)
            nearer = (rock_dist >= 0) & ((dist[candidate] < 0) | (rock_dist < dist[candidate]))
            dist[candidate[nearer]] = rock_dist[nearer]
            normal[candidate[nearer]] = rock_normal[nearer]
        return dist, normal

    def _mujoco(self, data, origin, dirs_world, mask) -> tuple[np.ndarray, np.ndarray]:
        n = len(dirs_world)
        dist, geom, normal = np.empty(n), np.empty(n, np.int32), np.empty(3 * n)
        mujoco.mj_multiRay(
            self.world.model,
            data,
            np.asarray(origin, np.float64),
            np.ascontiguousarray(dirs_world, np.float64).ravel(),
            mask,
            1,
            -1,
            geom,
            dist,
            normal,
            n,
            self.max_range_m,
        )
        return dist, normal.reshape(n, 3)

    def _embree_ground(self, data, origin, dirs_world) -> tuple[np.ndarray, np.ndarray]:
        result = self._run(self._scenes(data)[0], origin, dirs_world, output=1)
        dist = self._distance(result)
        normal = result["Ng"].astype(np.float64)
        length = np.linalg.norm(normal, axis=1, keepdims=True)
        normal = np.divide(normal, length, out=np.zeros_like(normal), where=length > 0)
        return dist, normal

    def _embree_distance(self, scene, origin, dirs_world) -> np.ndarray:
        if scene is None:
            return np.full(len(dirs_world), -1.0)
        return self._distance(self._run(scene, origin, dirs_world, output=1))

    @staticmethod
    def _run(scene, origin, dirs_world, output: int) -> dict:
        n = len(dirs_world)
        origins = np.broadcast_to(np.asarray(origin, np.float32), (n, 3)).copy()
        return scene.run(origins, np.ascontiguousarray(dirs_world, np.float32), output=output)

    def _distance(self, result: dict) -> np.ndarray:
        dist = result["tfar"].astype(np.float64)
        dist[(result["geomID"] < 0) | (dist > self.max_range_m)] = -1.0
        return dist

    def _scenes(self, data):
        # BVHs built once per world (about 7 CPU s for 5 M triangles), shared by every LiDAR on it.
        scenes = self.world._embree_scene
        if scenes is None:
            vertices, faces = ray_mesh_world(self.world, data)
            boxes = rock_boxes(self.world, data)
            scenes = (_embree_scene(vertices, faces), _embree_scene(*boxes) if len(boxes[1]) else None)
            self.world._embree_scene = scenes
            log.info("Embree scenes: %d ground triangles, %d rock boxes", len(faces), len(boxes[1]) // 12)
        return scenes


def _embree_scene(vertices: np.ndarray, faces: np.ndarray):
    from embreex import rtcore_scene
    from embreex.mesh_construction import TriangleMesh

    scene = rtcore_scene.EmbreeScene()
    TriangleMesh(scene, vertices.astype(np.float32), faces.astype(np.int32))
    # Embree builds its BVH lazily; one ray now keeps that cost out of the first scan.
    scene.run(np.zeros((1, 3), np.float32), np.array([[0.0, 0.0, -1.0]], np.float32), output=0)
    return scene


# unit cube corners and its 12 triangles
_CORNERS = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], np.float64)
_CUBE_FACES = np.array(
    [
        [0, 1, 3],
        [0, 3, 2],
        [4, 6, 7],
        [4, 7, 5],
        [0, 4, 5],
        [0, 5, 1],
        [2, 3, 7],
        [2, 7, 6],
        [0, 2, 6],
        [0, 6, 4],
        [1, 5, 7],
        [1, 7, 3],
    ],
    np.int32,
)


def rock_boxes(world: World, data: mujoco.MjData) -> tuple[np.ndarray, np.ndarray]:
    """Triangles of one box around each rock ellipsoid (its semi-axes, slightly padded)."""
    ids = np.asarray(world.rock_geom_ids, dtype=int)
    if not len(ids):
        return np.zeros((0, 3)), np.zeros((0, 3), np.int32)
    # pad by 1 % + 1 mm so float32 rounding can never put a rock's surface outside its box
    half = world.model.geom_size[ids] * 1.01 + 1e-3
    rotation = data.geom_xmat[ids].reshape(-1, 3, 3)
    corners = np.einsum("rij,rkj->rki", rotation, _CORNERS[None] * half[:, None, :]) + data.geom_xpos[ids][:, None]
    faces = _CUBE_FACES[None] + 8 * np.arange(len(ids))[:, None, None]
    return corners.reshape(-1, 3), faces.reshape(-1, 3)
