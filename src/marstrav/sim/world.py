"""The MuJoCo world built from a terrain product: ground, rocks, light, gravity.

One surface, three geoms, each for one job (they share the DTM's vertices, the cell
centres of the terrain grid, and MuJoCo's hfield triangulation):

- contact: an hfield, collision on, hidden (group ``CONTACT_GROUND``); optionally
  decimated by ``contact_stride`` for speed, full resolution by default;
- rays: a mesh twin with collision off (group ``RAY_TERRAIN``), because MuJoCo casts
  rays against a mesh through its BVH (hfield rays test every cell under the ray);
- camera: two visual hfields (group ``VISUAL_GROUND``): a fine patch that follows the
  rover and a coarse, min-pooled one for the far field, so llvmpipe renders ~50k
  triangles instead of the 5M of a full 0.05 m DTM (see ``VisualGround``). Cameras
  draw ``World.render_model()``, the same model with stand-ins for the two hidden
  big assets, so a GL context takes 0.3 s to make instead of ~10 s.

Large rocks are ellipsoid geoms (group ``ROCKS``) of static bodies, one per map
cell, which collide and are hit by rays. Frames: the terrain's local ENU frame (x east,
y north, z up, metres, origin at the DTM centre) is MuJoCo's world frame.

MuJoCo 4.0.1 facts this layout relies on (measured): ``mj_multiRay`` culls a body by
a bounding volume made from its *colliding* geoms only, so the collision-free ray
mesh lives in a body with no colliding geom (it is then always tested, correctly);
the world body is avoided for ray geoms for the same reason.
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from enum import IntEnum

import mujoco
import numpy as np
from scipy import ndimage

from marstrav.configs.sim import ContactConfig, VisualConfig, WorldConfig  # noqa: F401 - conf/sim, re-exported
from marstrav.errors import InputError
from marstrav.terrain.product import TerrainProduct

log = logging.getLogger(__name__)


class WorldInputError(InputError, ValueError):
    """A terrain product or a config value the simulator cannot use."""


class GeomGroup(IntEnum):
    """Geom groups: masks for rays (``World.ray_geomgroup``) and for the camera."""

    VISUAL_GROUND = 0
    ROCKS = 1
    ROVER = 2
    CONTACT_GROUND = 3
    RAY_TERRAIN = 4


# Groups the camera renders; the hidden contact hfield and ray mesh are left out.
VISIBLE_GROUPS = (GeomGroup.VISUAL_GROUND, GeomGroup.ROCKS, GeomGroup.ROVER)


@dataclass(frozen=True)
class SurfaceGrid:
    """The DTM as hfield vertices: row 0 south (MuJoCo's order), column 0 west."""

    elevation_m: np.ndarray  # float32 (rows, cols), NaN filled
    resolution_m: float

    @property
    def shape(self) -> tuple[int, int]:
        return self.elevation_m.shape

    @property
    def half_size_m(self) -> tuple[float, float]:
        """Half extent (x, y) of the vertex grid: first to last cell centre."""
        rows, cols = self.shape
        return (cols - 1) * self.resolution_m / 2, (rows - 1) * self.resolution_m / 2

    @property
    def z_range_m(self) -> tuple[float, float]:
        return float(self.elevation_m.min()), float(self.elevation_m.max())

    def height_m(self, x_m, y_m) -> np.ndarray:
        """Ground height on MuJoCo's hfield triangles (rocks excluded), clamped to the grid."""
        rows, cols = self.shape
        hx, hy = self.half_size_m
        u = np.clip((np.asarray(x_m, float) + hx) / self.resolution_m, 0, cols - 1 - 1e-9)
        v = np.clip((np.asarray(y_m, float) + hy) / self.resolution_m, 0, rows - 1 - 1e-9)
        c, r = np.floor(u).astype(int), np.floor(v).astype(int)
        fu, fv = u - c, v - r
        z = self.elevation_m
        z00, z11 = z[r, c], z[r + 1, c + 1]
        # Triangles split along (r, c)-(r+1, c+1), as mj_rayHfield and the mesh twin.
        lower = fu >= fv
        z_lower = z00 + fu * (z[r, c + 1] - z00) + fv * (z11 - z[r, c + 1])
        z_upper = z00 + fv * (z[r + 1, c] - z00) + fu * (z11 - z[r + 1, c])
        return np.where(lower, z_lower, z_upper)


@dataclass
class World:
    """A compiled world and what the sensors need to use it."""

    model: mujoco.MjModel
    surface: SurfaceGrid
    texture_rgb: np.ndarray  # (rows, cols, 3) uint8, row 0 north (MuJoCo's texture order)
    rock_geom_ids: np.ndarray
    visual_ground: VisualGround
    config: WorldConfig
    name: str = "world"
    build_light_spec: Callable[[], mujoco.MjSpec] | None = field(default=None, repr=False)
    _render_model: mujoco.MjModel | None = field(default=None, repr=False)
    _embree_scene: object | None = field(default=None, repr=False)  # raycast.Raycaster's BVH, built once

    def render_model(self) -> mujoco.MjModel:
        """The model cameras draw: the same bodies and geoms as ``model``, light assets.

        The hidden contact hfield and ray mesh (millions of triangles a GL context
        would upload and keep) get tiny stand-ins; all else matches index for index, so
        this model renders the simulation's ``MjData``. Built once, on first use.
        """
        if self._render_model is None:
            model = self.build_light_spec().compile()
            sizes = ("ngeom", "nbody", "ncam", "nlight", "nq", "nsite")
            if any(getattr(model, n) != getattr(self.model, n) for n in sizes):
                raise RuntimeError("render model does not match the simulation model")
            model.tex_data[:] = self.model.tex_data
            for name in ("ground_far", "ground_near"):
                sim, own = (mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_HFIELD, name) for m in (self.model, model))
                n = self.model.hfield_nrow[sim] * self.model.hfield_ncol[sim]
                model.hfield_data[model.hfield_adr[own] : model.hfield_adr[own] + n] = self.model.hfield_data[
                    self.model.hfield_adr[sim] : self.model.hfield_adr[sim] + n
                ]
            model.geom_pos[:] = self.model.geom_pos
            model.vis.map.znear = self.model.vis.map.znear
            self._render_model = model
        return self._render_model

    @property
    def ray_geomgroup(self) -> np.ndarray:
        """``geomgroup`` mask for ``mj_multiRay``: the ray mesh and the rocks, never the rover."""
        mask = np.zeros(mujoco.mjNGROUP, np.uint8)
        mask[[GeomGroup.RAY_TERRAIN, GeomGroup.ROCKS]] = 1
        return mask

    @property
    def gravity_mps2(self) -> float:
        return float(-self.model.opt.gravity[2])


def build_world(
    terrain: TerrainProduct, cfg: WorldConfig, attach: Iterable[Callable[[mujoco.MjSpec], None]] = ()
) -> World:
    """Compile the MuJoCo world of ``terrain``; ``attach`` callables add the rover etc."""
    surface = SurfaceGrid(_filled_elevation(terrain), float(terrain.resolution_m))
    texture = _checked_texture(terrain)
    rocks = _checked_rocks(terrain)
    attach = list(attach)
    spec, visual = _world_spec(terrain.name, surface, texture, rocks, cfg, attach, light=False)
    model = spec.compile()
    _write_ground_data(model, surface, cfg)
    visual.write_far(model)
    visual.recentre(model, None, 0.0, 0.0)  # valid near patch before any renderer uploads it
    model.vis.map.znear = cfg.visual.camera_near_m / max(model.stat.extent, 1e-6)
    rock_ids = np.array(
        [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, f"rock_{i}") for i in range(len(rocks))], dtype=int
    )
    log.info(
        "world %s: %dx%d grid at %.3f m, %d rocks, %d geoms",
        terrain.name,
        *surface.shape,
        surface.resolution_m,
        len(rocks),
        model.ngeom,
    )

    def light_spec() -> mujoco.MjSpec:
        return _world_spec(terrain.name, surface, texture, rocks, cfg, attach, light=True)[0]

    return World(model, surface, texture, rock_ids, visual, cfg, terrain.name, light_spec)


def _world_spec(
    name: str, surface: SurfaceGrid, texture: np.ndarray, rocks: np.ndarray, cfg: WorldConfig, attach: list, light: bool
) -> tuple[mujoco.MjSpec, VisualGround]:
    """The world's spec; ``light`` swaps the hidden contact hfield and ray mesh for stand-ins."""
    spec = mujoco.MjSpec()
    spec.modelname = name
    _set_options(spec, cfg)
    _add_contact_ground(spec, surface, cfg, light)
    _add_ray_mesh(spec, surface, light)
    _add_rocks(spec, surface, rocks, cfg)
    visual = VisualGround.add_to(spec, surface, texture, cfg.visual)
    _add_light_and_sky(spec, cfg.visual)
    for add in attach:
        add(spec)
    return spec, visual


# ---------------------------------------------------------------- input checks


def _filled_elevation(terrain: TerrainProduct) -> np.ndarray:
    """Elevation in hfield order (row 0 south); NaN holes take the nearest valid value."""
    elevation = np.asarray(terrain.elevation_m)
    if elevation.ndim != 2 or min(elevation.shape) < 2:
        raise WorldInputError(
            terrain.name, f"elevation_m must be a 2-D grid of at least 2x2, got shape {elevation.shape}"
        )
    if not np.issubdtype(elevation.dtype, np.floating):
        raise WorldInputError(terrain.name, f"elevation_m must be floating point, got {elevation.dtype}")
    if not (np.isfinite(terrain.resolution_m) and terrain.resolution_m > 0):
        raise WorldInputError(terrain.name, f"resolution_m must be positive, got {terrain.resolution_m}")
    valid = np.isfinite(elevation)
    if not valid.any():
        raise WorldInputError(terrain.name, "elevation_m has no finite value (all NaN/nodata)")
    if not valid.all():
        # Holes would be cliffs or spikes; the nearest valid height is the least surprising.
        log.warning("terrain %s: filling %d NaN cells with the nearest valid height", terrain.name, int((~valid).sum()))
        _, (ri, ci) = ndimage.distance_transform_edt(~valid, return_indices=True)
        elevation = elevation[ri, ci]
    return np.ascontiguousarray(np.flipud(elevation), dtype=np.float32)


def _checked_texture(terrain: TerrainProduct) -> np.ndarray:
    texture = np.asarray(terrain.texture_rgb)
    if texture.shape != (*terrain.elevation_m.shape, 3):
        raise WorldInputError(
            terrain.name,
            f"texture_rgb must have shape {(*terrain.elevation_m.shape, 3)} "
            f"(the elevation grid, RGB), got {texture.shape}",
        )
    if texture.dtype != np.uint8:
        raise WorldInputError(terrain.name, f"texture_rgb must be uint8, got {texture.dtype}")
    return np.ascontiguousarray(texture)


def _checked_rocks(terrain: TerrainProduct) -> np.ndarray:
    rocks = np.asarray(terrain.rocks, dtype=float)
    if rocks.size == 0:
        return np.zeros((0, 4))
    if rocks.ndim != 2 or rocks.shape[1] != 4:
        raise WorldInputError(
            terrain.name, f"rocks must be (n, 4) [x_m, y_m, diameter_m, height_m], got shape {rocks.shape}"
        )
    if not np.isfinite(rocks).all() or (rocks[:, 2:] <= 0).any():
        raise WorldInputError(terrain.name, "rocks need finite positions and positive diameter and height")
    return rocks


# ---------------------------------------------------------------- spec pieces


def _set_options(spec: mujoco.MjSpec, cfg: WorldConfig) -> None:
    spec.option.timestep = cfg.timestep_s
    spec.option.gravity = [0.0, 0.0, -cfg.gravity_mps2]
    spec.option.integrator = getattr(mujoco.mjtIntegrator, f"mjINT_{cfg.integrator.upper()}")


def _hfield_normalised(z: np.ndarray, z_min: float, z_span: float) -> np.ndarray:
    return ((z - z_min) / z_span).astype(np.float32).ravel()


def _z_span(surface: SurfaceGrid) -> tuple[float, float]:
    z_min, z_max = surface.z_range_m
    return z_min, max(z_max - z_min, 1e-3)  # MuJoCo needs a positive elevation range


def _add_contact_ground(spec: mujoco.MjSpec, surface: SurfaceGrid, cfg: WorldConfig, light: bool = False) -> None:
    k = cfg.contact_stride
    z = surface.elevation_m[::k, ::k]
    rows, cols = z.shape
    res = surface.resolution_m * k
    z_min, z_span = _z_span(surface)
    hx, hy = surface.half_size_m
    # A stride that does not divide the grid drops the far edge; centre on what is kept.
    centre = (-hx + (cols - 1) * res / 2, -hy + (rows - 1) * res / 2)
    hfield = spec.add_hfield(
        name="ground_contact",
        nrow=2 if light else rows,
        ncol=2 if light else cols,
        size=[(cols - 1) * res / 2, (rows - 1) * res / 2, z_span, cfg.hfield_base_m],
    )
    hfield.userdata = np.array([0, 0, 0, 1], np.float32) if light else _hfield_normalised(z, z_min, z_span)
    spec.worldbody.add_geom(
        name="ground_contact",
        type=mujoco.mjtGeom.mjGEOM_HFIELD,
        hfieldname="ground_contact",
        pos=[centre[0], centre[1], z_min],
        group=GeomGroup.CONTACT_GROUND,
        friction=list(cfg.contact.friction),
        solref=list(cfg.contact.solref),
        solimp=list(cfg.contact.solimp),
        rgba=[0.5, 0.4, 0.3, 1.0],
    )


def _add_ray_mesh(spec: mujoco.MjSpec, surface: SurfaceGrid, light: bool = False) -> None:
    rows, cols = (2, 2) if light else surface.shape
    hx, hy = surface.half_size_m
    x = np.linspace(-hx, hx, cols, dtype=np.float64)
    y = np.linspace(-hy, hy, rows, dtype=np.float64)
    xx, yy = np.meshgrid(x, y)
    z = np.full((2, 2), surface.z_range_m[0]) if light else surface.elevation_m
    vertices = np.stack([xx, yy, z], axis=-1).astype(np.float32).ravel()
    idx = np.arange(rows * cols, dtype=np.int32).reshape(rows, cols)
    a, b, c, d = idx[:-1, :-1], idx[:-1, 1:], idx[1:, :-1], idx[1:, 1:]
    # Same two triangles per cell as MuJoCo's hfield, counter-clockwise seen from above.
    faces = np.concatenate([np.stack([a, b, d], -1).reshape(-1, 3), np.stack([a, d, c], -1).reshape(-1, 3)]).ravel()
    mesh = spec.add_mesh(name="ground_rays")
    mesh.uservert = vertices
    mesh.userface = faces
    mesh.inertia = mujoco.mjtMeshInertia.mjMESH_INERTIA_SHELL  # an open surface has no volume
    # Static body: give it a unit inertia rather than one computed from a flat, massless shell.
    body = spec.worldbody.add_body(name="ground_rays", explicitinertial=True, mass=1.0, inertia=[1, 1, 1])
    body.add_geom(
        name="ground_rays",
        type=mujoco.mjtGeom.mjGEOM_MESH,
        meshname="ground_rays",
        contype=0,
        conaffinity=0,
        group=GeomGroup.RAY_TERRAIN,
        rgba=[0.5, 0.5, 0.5, 1.0],
    )


def rock_centre_z_m(surface: SurfaceGrid, rocks: np.ndarray) -> np.ndarray:
    """Ellipsoid centres at the lowest ground under each rock's centre cross, so no gap shows."""
    if not len(rocks):
        return np.zeros(0)
    r = rocks[:, 2] / 2
    offsets = np.array([[0, 0], [1, 0], [-1, 0], [0, 1], [0, -1]]) * 0.5
    xs = rocks[:, :1] + offsets[:, 0] * r[:, None]
    ys = rocks[:, 1:2] + offsets[:, 1] * r[:, None]
    return surface.height_m(xs, ys).min(axis=1)


def _add_rocks(spec: mujoco.MjSpec, surface: SurfaceGrid, rocks: np.ndarray, cfg: WorldConfig) -> None:
    """Large rocks: ellipsoids (radius D/2, exposed height h), static bodies per map cell.

    One body per ``rock_cell_m`` square: mj_multiRay tests a body's bounding sphere
    before its geoms, so a ray only visits the rocks of the cells along its way.
    """
    if not len(rocks):
        return
    hx, hy = surface.half_size_m
    cell = np.floor((rocks[:, :2] + [hx, hy]) / cfg.rock_cell_m).astype(int)
    bodies: dict[tuple[int, int], mujoco.MjsBody] = {}
    contact = cfg.contact
    for i, ((x, y, diameter, height), z, key) in enumerate(
        zip(rocks, rock_centre_z_m(surface, rocks), map(tuple, cell))
    ):
        if key not in bodies:
            bodies[key] = spec.worldbody.add_body(
                name=f"rocks_{key[0]}_{key[1]}", explicitinertial=True, mass=1.0, inertia=[1, 1, 1]
            )
        bodies[key].add_geom(
            name=f"rock_{i}",
            type=mujoco.mjtGeom.mjGEOM_ELLIPSOID,
            size=[diameter / 2, diameter / 2, height],
            pos=[x, y, z],
            group=GeomGroup.ROCKS,
            friction=list(contact.friction),
            solref=list(contact.solref),
            solimp=list(contact.solimp),
            rgba=[0.42, 0.3, 0.24, 1.0],
        )


def _add_light_and_sky(spec: mujoco.MjSpec, visual: VisualConfig) -> None:
    az, el = np.radians(visual.sun_azimuth_deg), np.radians(visual.sun_elevation_deg)
    towards_sun = np.array([np.cos(el) * np.sin(az), np.cos(el) * np.cos(az), np.sin(el)])
    spec.worldbody.add_light(
        name="sun",
        type=mujoco.mjtLightType.mjLIGHT_DIRECTIONAL,
        pos=list(100 * towards_sun),
        dir=list(-towards_sun),
        castshadow=False,
        diffuse=list(visual.sun_diffuse),
        specular=[0.1, 0.1, 0.1],
        ambient=[0, 0, 0],
    )
    spec.visual.headlight.ambient = list(visual.ambient)
    spec.visual.headlight.diffuse = [0.15, 0.15, 0.15]
    spec.visual.headlight.specular = [0.0, 0.0, 0.0]
    spec.visual.rgba.haze = [*visual.sky_horizon_rgb, 1.0]
    spec.visual.quality.numslices = visual.sphere_slices
    spec.visual.quality.numstacks = max(4, visual.sphere_slices // 2)
    spec.add_texture(
        name="sky",
        type=mujoco.mjtTexture.mjTEXTURE_SKYBOX,
        builtin=mujoco.mjtBuiltin.mjBUILTIN_GRADIENT,
        width=64,
        height=64,
        rgb1=list(visual.sky_zenith_rgb),
        rgb2=list(visual.sky_horizon_rgb),
    )


def _write_ground_data(model: mujoco.MjModel, surface: SurfaceGrid, cfg: WorldConfig) -> None:
    """Rewrite the contact hfield as normalised heights (the compiler rescales userdata)."""
    hid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_HFIELD, "ground_contact")
    z = surface.elevation_m[:: cfg.contact_stride, :: cfg.contact_stride]
    z_min, z_span = _z_span(surface)
    adr = model.hfield_adr[hid]
    model.hfield_data[adr : adr + z.size] = _hfield_normalised(z, z_min, z_span)


# ---------------------------------------------------------------- what the camera sees


def _far_ground(surface: SurfaceGrid, cfg: VisualConfig) -> np.ndarray:
    """Coarse ground: each vertex at the lowest DTM height around it, minus a drop.

    A triangle of these vertices lies under every DTM point it covers, so the fine
    patch always hides it where both exist.
    """
    k = cfg.far_stride
    z = surface.elevation_m
    pooled = ndimage.minimum_filter(z, size=2 * k + 1, mode="nearest")
    rows = np.linspace(0, z.shape[0] - 1, max(2, (z.shape[0] - 1) // k + 1)).round().astype(int)
    cols = np.linspace(0, z.shape[1] - 1, max(2, (z.shape[1] - 1) // k + 1)).round().astype(int)
    return (pooled[np.ix_(rows, cols)] - cfg.far_drop_m).astype(np.float32)


@dataclass
class VisualGround:
    """Fine ground patch following the rover plus a coarse ground for the far field.

    The coarse ground is min-pooled and lowered by ``far_drop_m``, so it stays under
    the fine patch wherever both exist and only shows beyond the patch. Moving the
    patch rewrites its hfield and texture in the model; the camera then uploads them.
    ``near_origin_rc`` is the state of one model's patch: ``World.visual_ground`` has
    the one ``build_world`` wrote, each camera its own copy (``RgbCamera``).
    """

    surface: SurfaceGrid
    texture_rgb: np.ndarray
    config: VisualConfig
    near_vertices: int  # per side, in patch vertices
    far_z_m: np.ndarray  # coarse ground heights, hfield order
    near_origin_rc: tuple[int, int] | None = None  # (row, col) of the patch's first DTM vertex

    @classmethod
    def add_to(
        cls, spec: mujoco.MjSpec, surface: SurfaceGrid, texture_rgb: np.ndarray, cfg: VisualConfig
    ) -> VisualGround:
        rows, cols = surface.shape
        k = cfg.near_stride
        wanted = int(np.ceil(cfg.near_size_m / (surface.resolution_m * k))) + 1
        near_n = max(2, min(wanted, (min(rows, cols) - 1) // k + 1))
        ground = cls(surface, texture_rgb, cfg, near_n, _far_ground(surface, cfg))
        z_min, z_span = _z_span(surface)
        far_min, far_span = float(ground.far_z_m.min()), max(float(np.ptp(ground.far_z_m)), 1e-3)
        hx, hy = surface.half_size_m
        near_half = (near_n - 1) * k * surface.resolution_m / 2
        for name, shape, size, z0, tex_shape in (
            ("ground_far", ground.far_z_m.shape, [hx, hy, far_span], far_min, (rows, cols)),
            ("ground_near", (near_n, near_n), [near_half, near_half, z_span], z_min, (ground.near_texels,) * 2),
        ):
            hfield = spec.add_hfield(name=name, nrow=shape[0], ncol=shape[1], size=[*size, 0.1])
            hfield.userdata = np.linspace(0, 1, shape[0] * shape[1], dtype=np.float32)  # replaced after compile
            spec.add_texture(
                name=name,
                type=mujoco.mjtTexture.mjTEXTURE_2D,
                builtin=mujoco.mjtBuiltin.mjBUILTIN_FLAT,
                width=tex_shape[1],
                height=tex_shape[0],
                rgb1=[0.6, 0.45, 0.35],
                rgb2=[0.6, 0.45, 0.35],
            )
            material = spec.add_material(name=name, texrepeat=[1, 1], specular=0.05, shininess=0.1)
            material.textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = name
            spec.worldbody.add_geom(
                name=name,
                type=mujoco.mjtGeom.mjGEOM_HFIELD,
                hfieldname=name,
                material=name,
                pos=[0, 0, z0],
                contype=0,
                conaffinity=0,
                group=GeomGroup.VISUAL_GROUND,
            )
        return ground

    @property
    def near_texels(self) -> int:
        return (self.near_vertices - 1) * self.config.near_stride + 1

    def write_far(self, model: mujoco.MjModel) -> None:
        """Write the coarse ground and the full texture into the compiled model."""
        far_min, far_span = float(self.far_z_m.min()), max(float(np.ptp(self.far_z_m)), 1e-3)
        hid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_HFIELD, "ground_far")
        adr = model.hfield_adr[hid]
        model.hfield_data[adr : adr + self.far_z_m.size] = _hfield_normalised(self.far_z_m, far_min, far_span)
        tid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_TEXTURE, "ground_far")
        adr = model.tex_adr[tid]
        model.tex_data[adr : adr + self.texture_rgb.size] = self.texture_rgb.ravel()

    def recentre(self, model: mujoco.MjModel, data: mujoco.MjData | None, x_m: float, y_m: float) -> bool:
        """Move the fine patch under (x, y) if it drifted off; True when model data changed."""
        res, k = self.surface.resolution_m, self.config.near_stride
        rows, cols = self.surface.shape
        hx, hy = self.surface.half_size_m
        span = (self.near_vertices - 1) * k  # patch side in DTM vertices
        if self.near_origin_rc is not None:
            r0, c0 = self.near_origin_rc
            centre = (-hx + (c0 + span / 2) * res, -hy + (r0 + span / 2) * res)
            if max(abs(x_m - centre[0]), abs(y_m - centre[1])) < self.config.recentre_m:
                return False
        c0 = int(np.clip(round((x_m + hx) / res - span / 2), 0, cols - 1 - span))
        r0 = int(np.clip(round((y_m + hy) / res - span / 2), 0, rows - 1 - span))
        self.near_origin_rc = (r0, c0)
        z = self.surface.elevation_m[r0 : r0 + span + 1 : k, c0 : c0 + span + 1 : k]
        z_min, z_span = _z_span(self.surface)
        hid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_HFIELD, "ground_near")
        model.hfield_data[model.hfield_adr[hid] : model.hfield_adr[hid] + z.size] = _hfield_normalised(z, z_min, z_span)
        # Texture rows run north to south, hfield rows south to north.
        top = rows - 1 - (r0 + span)
        crop = self.texture_rgb[top : top + span + 1, c0 : c0 + span + 1]
        tid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_TEXTURE, "ground_near")
        model.tex_data[model.tex_adr[tid] : model.tex_adr[tid] + crop.size] = crop.ravel()
        gid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "ground_near")
        pos = [-hx + (c0 + span / 2) * res, -hy + (r0 + span / 2) * res, z_min]
        model.geom_pos[gid] = pos
        if data is not None:
            data.geom_xpos[gid] = pos  # a static geom: keep data in step without a forward pass
        return True
