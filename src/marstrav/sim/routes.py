"""Route planning: training segments and fixed test routes on one terrain.

The paper ("Data Production") drives many segments that avoid hazards (craters,
steep slopes, rocks) and cover the terrain units; its ablation protocol drives fixed
test routes at several constant speeds. Here: a strip of the map (the test region)
holds the test routes only, a guard band separates it from the training ground, and
the split is by route (train/val/test), never by frame. Validation segments are a
share of the training ground's, or (``regions.val_fraction``) drawn in a strip along
the opposite edge behind its own guard band, so that validation is held out in space
as the test is. Segments grow from seeded random starts with bounded, rate-limited
curvature (the rover turns no tighter than `min_turn_radius_m`), steering by a
look-ahead over the hazard map; the plan keeps the candidates whose summed unit
coverage best matches the units' share of the drivable ground.
"""

from __future__ import annotations

import json
import zlib
from dataclasses import asdict, dataclass, field, fields, replace
from pathlib import Path

import numpy as np

from marstrav.errors import InputError
from marstrav.figures import pyplot, save_png
from marstrav.io.files import write_json
from marstrav.io.manifest import SPLITS
from marstrav.sim.hazards import (
    GroundLookup,
    HazardConfig,
    HazardMap,
    RegionConfig,
    hazard_map,
    region_boxes_m,
    region_ground,
    unit_cell_counts,
)
from marstrav.terrain.product import TERRAIN_UNITS, TerrainProduct


@dataclass
class PathConfig:
    """Shape of a drivable path (bounded, smoothly changing curvature)."""

    waypoint_spacing_m: float = 0.25
    min_turn_radius_m: float = 2.5
    curvature_rate_per_m2: float = 0.3  # max change of curvature (1/m) per metre driven
    curvature_wander_per_m: float = 0.1  # random-walk std of the wanted curvature per sqrt(m)
    curvature_reversion_per_m: float = 0.2  # pull of the wanted curvature back to straight
    lookahead_m: float = 2.5  # free run-out checked ahead of every step
    attempts_per_route: int = 30  # give up when fewer than 1 in this many tries succeed

    def __post_init__(self):
        if min(self.waypoint_spacing_m, self.min_turn_radius_m, self.curvature_rate_per_m2) <= 0:
            raise ValueError("path: waypoint_spacing_m, min_turn_radius_m, curvature_rate_per_m2 must be > 0")
        if self.lookahead_m < self.waypoint_spacing_m or self.attempts_per_route < 1:
            raise ValueError("path: lookahead_m must be >= waypoint_spacing_m and attempts_per_route >= 1")


@dataclass
class SegmentConfig:
    """How many routes of which length, and their speeds."""

    count: int = 40
    length_min_m: float = 8.0
    length_max_m: float = 25.0
    speeds_mps: list = field(default_factory=lambda: [0.3, 0.6, 0.9])
    val_fraction: float = 0.0  # training segments only: share held out for validation
    candidate_factor: float = 3.0  # candidates grown per kept route, for coverage balance

    def __post_init__(self):
        if not (isinstance(self.count, int) and self.count >= 0):
            raise ValueError(f"count={self.count!r} must be a whole number >= 0")
        if not 0 < self.length_min_m <= self.length_max_m:
            raise ValueError(f"need 0 < length_min_m <= length_max_m, got {self.length_min_m}, {self.length_max_m}")
        if not self.speeds_mps or min(self.speeds_mps) <= 0:
            raise ValueError(f"speeds_mps={self.speeds_mps!r} must list speeds > 0")
        if not (0 <= self.val_fraction < 1 and self.candidate_factor >= 1):
            raise ValueError("need 0 <= val_fraction < 1 and candidate_factor >= 1")


@dataclass
class RouteConfig:
    """Config `routes` (conf/routes/default.yaml)."""

    hazards: HazardConfig = field(default_factory=HazardConfig)
    regions: RegionConfig = field(default_factory=RegionConfig)
    path: PathConfig = field(default_factory=PathConfig)
    training: SegmentConfig = field(default_factory=lambda: SegmentConfig(val_fraction=0.2))
    test: SegmentConfig = field(default_factory=lambda: SegmentConfig(count=8, length_max_m=15.0))


@dataclass
class Route:
    """One drive: a polyline at constant speed. Test routes share `base_route_id`
    across their speeds; training routes are their own base."""

    route_id: str
    base_route_id: str
    split: str
    waypoints_xy_m: np.ndarray  # (n, 2) local ENU, every ~waypoint_spacing_m
    start_yaw_rad: float  # heading at the first waypoint, from +x (east) toward +y
    speed_mps: float
    length_m: float
    unit_coverage: dict  # TERRAIN_UNITS -> fraction of the route length over that unit

    def to_dict(self) -> dict:
        out = asdict(self)
        out["waypoints_xy_m"] = self.waypoints_xy_m.tolist()
        return out

    @classmethod
    def from_dict(cls, data: dict) -> Route:
        return cls(**{**data, "waypoints_xy_m": np.asarray(data["waypoints_xy_m"], dtype=np.float64)})


@dataclass
class RoutePlan:
    """All routes of one terrain, the region boxes and the coverage report."""

    terrain: str
    seed: int
    regions_m: dict  # "test"/"guard"/"training" (and "val"/"val_guard") -> [x_min, x_max, y_min, y_max]
    unit_share_drivable: dict  # "training"/"test" (and "val") region -> unit -> share of free cells
    unit_coverage: dict  # split -> unit -> share of that split's route length
    config: dict  # the RouteConfig used, as plain values
    routes: list

    def routes_in(self, split: str) -> list:
        return [route for route in self.routes if route.split == split]

    def to_dict(self) -> dict:
        return {
            **{f.name: getattr(self, f.name) for f in fields(self) if f.name != "routes"},
            "routes": [route.to_dict() for route in self.routes],
        }

    @classmethod
    def from_dict(cls, data: dict) -> RoutePlan:
        return cls(**{**data, "routes": [Route.from_dict(r) for r in data["routes"]]})

    def to_json(self, path: str | Path) -> Path:
        return write_json(path, self.to_dict())

    @classmethod
    def from_json(cls, path: str | Path) -> RoutePlan:
        return cls.from_dict(json.loads(Path(path).read_text()))


def as_route_config(cfg) -> RouteConfig:
    """A RouteConfig from itself or from the `routes` config node (instantiated)."""
    if isinstance(cfg, RouteConfig):
        return cfg
    from hydra.utils import instantiate

    try:
        built = instantiate(cfg)
    except Exception as err:  # a typo or bad value: one line naming it, not a traceback
        root = err
        while root.__cause__ is not None:
            root = root.__cause__
        raise InputError("routes config", str(root).splitlines()[0]) from err
    if not isinstance(built, RouteConfig):
        raise InputError("routes config", "expected _target_: marstrav.sim.routes.RouteConfig")
    return built


def polyline_length_m(waypoints_xy_m: np.ndarray) -> float:
    return float(np.linalg.norm(np.diff(waypoints_xy_m, axis=0), axis=1).sum())


def resample_by_length(waypoints_xy_m: np.ndarray, step_m: float) -> np.ndarray:
    """Points at the midpoints of equal pieces (<= step_m) of the polyline."""
    arc_m = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(waypoints_xy_m, axis=0), axis=1))])
    pieces = max(1, int(np.ceil(arc_m[-1] / step_m)))
    s_m = (np.arange(pieces) + 0.5) * arc_m[-1] / pieces
    return np.column_stack([np.interp(s_m, arc_m, waypoints_xy_m[:, 0]), np.interp(s_m, arc_m, waypoints_xy_m[:, 1])])


def unit_lengths_m(waypoints_xy_m: np.ndarray, hazards: HazardMap) -> np.ndarray:
    """Length of the polyline over each terrain unit (classes map, nearest cell),
    sampled every 1/8 cell."""
    points = resample_by_length(waypoints_xy_m, hazards.product.resolution_m / 8.0)
    row, col, _inside = hazards.cell_of(points[:, 0], points[:, 1])
    counts = np.bincount(hazards.product.classes[row, col], minlength=len(TERRAIN_UNITS))[: len(TERRAIN_UNITS)]
    return counts * (polyline_length_m(waypoints_xy_m) / len(points))


def as_unit_dict(values: np.ndarray) -> dict:
    """Shares of a per-unit vector, keyed by unit name (zeros if it sums to zero)."""
    total = float(np.sum(values))
    return {unit: float(v) / total if total > 0 else 0.0 for unit, v in zip(TERRAIN_UNITS, values)}


def ramp_lookahead(
    xy_m: np.ndarray,
    yaw_rad: float,
    curvature_per_m: float,
    targets_per_m: np.ndarray,
    rate_per_m2: float,
    step_m: float,
    steps: int,
) -> tuple[np.ndarray, ...]:
    """Poses every `step_m` for `steps` steps along paths whose curvature ramps from
    the current one to each target (m,) at `rate_per_m2`: (m, steps) x, y, yaw, curvature.
    Midpoint integration of the heading; exact on straight lines."""
    s_m = np.arange(1, steps + 1) * step_m
    ramp = np.clip(targets_per_m[:, None] - curvature_per_m, -rate_per_m2 * s_m, rate_per_m2 * s_m)
    curvature = curvature_per_m + ramp
    turn = curvature * step_m
    yaw = yaw_rad + np.cumsum(turn, axis=1)
    x = xy_m[0] + np.cumsum(np.cos(yaw - turn / 2.0) * step_m, axis=1)
    y = xy_m[1] + np.cumsum(np.sin(yaw - turn / 2.0) * step_m, axis=1)
    return x, y, yaw, curvature


def check_spacing(cfg: PathConfig, resolution_m: float) -> tuple[float, int, int]:
    """Spacing of hazard checks (<= half a cell, dividing the waypoint spacing), the
    checks per waypoint step and the checks over the look-ahead."""
    per_waypoint = int(np.ceil(cfg.waypoint_spacing_m / (resolution_m / 2.0)))
    step_m = cfg.waypoint_spacing_m / per_waypoint
    return step_m, per_waypoint, max(per_waypoint, int(np.ceil(cfg.lookahead_m / step_m)))


def grow_path(
    start_xy_m: np.ndarray,
    yaw_rad: float,
    length_m: float,
    allows: GroundLookup,
    resolution_m: float,
    cfg: PathConfig,
    rng: np.random.Generator,
) -> np.ndarray:
    """Waypoints of a path grown from a start pose until `length_m` or a dead end.

    A wanted curvature wanders at random (mean-reverting); each step takes the
    target closest to it, among the straight-to-tightest fan, whose rate-limited
    look-ahead stays on the ground, and drives one waypoint spacing along it.
    """
    step_m, per_waypoint, checks = check_spacing(cfg, resolution_m)
    max_curvature = 1.0 / cfg.min_turn_radius_m
    fan = np.linspace(-max_curvature, max_curvature, 9)
    xy, yaw, curvature, wanted = np.asarray(start_xy_m, dtype=np.float64), float(yaw_rad), 0.0, 0.0
    points = [xy]
    for _ in range(int(np.ceil(length_m / cfg.waypoint_spacing_m))):
        wanted = wanted * (1.0 - cfg.curvature_reversion_per_m * cfg.waypoint_spacing_m) + rng.normal(
            0.0, cfg.curvature_wander_per_m * np.sqrt(cfg.waypoint_spacing_m)
        )
        # The wanted curvature alone first (the common case), then the fan nearest first.
        for options in (
            np.array([min(max(wanted, -max_curvature), max_curvature)]),
            fan[np.argsort(np.abs(fan - wanted), kind="stable")],
        ):
            x, y, yaws, curvatures = ramp_lookahead(
                xy, yaw, curvature, options, cfg.curvature_rate_per_m2, step_m, checks
            )
            ok = allows(x, y).all(axis=1)
            if ok.any():
                break
        else:
            break
        pick, at = int(np.argmax(ok)), per_waypoint - 1
        # Rounded to 0.1 mm so the JSON round trip is exact; the rounded point must hold.
        xy = np.round([x[pick, at], y[pick, at]], 4)
        if not allows(xy[0], xy[1]):
            break
        wanted, yaw, curvature = float(options[pick]), float(yaws[pick, at]), float(curvatures[pick, at])
        points.append(xy)
    return np.array(points)


def free_start_yaw(
    xy_m: np.ndarray, allows: GroundLookup, resolution_m: float, cfg: PathConfig, rng: np.random.Generator
) -> float | None:
    """A random heading, among eight, with a straight free look-ahead (None: boxed in)."""
    yaws = rng.uniform(-np.pi, np.pi) + np.arange(8) * (np.pi / 4.0)
    step_m, _per_waypoint, checks = check_spacing(cfg, resolution_m)
    s_m = np.arange(1, checks + 1) * step_m
    x = xy_m[0] + np.cos(yaws)[:, None] * s_m[None, :]
    y = xy_m[1] + np.sin(yaws)[:, None] * s_m[None, :]
    ok = np.flatnonzero(allows(x, y).all(axis=1))
    if not ok.size:
        return None
    yaw = yaws[rng.choice(ok)]
    return float(np.arctan2(np.sin(yaw), np.cos(yaw)))  # in [-pi, pi]


def route_rng(seed: int, terrain: str, stream: str) -> np.random.Generator:
    """One random stream per (seed, terrain, purpose): test routes stay fixed when
    the training count changes."""
    return np.random.default_rng([int(seed), zlib.crc32(terrain.encode()), zlib.crc32(stream.encode())])


def grow_candidates(
    hazards: HazardMap,
    ground: np.ndarray,
    cfg: SegmentConfig,
    path_cfg: PathConfig,
    rng: np.random.Generator,
    kind: str,
) -> list:
    """(waypoints, start yaw) of paths of at least `length_min_m` grown from random
    starts on the ground; InputError if fewer than `cfg.count` come out."""
    name, (x_m, y_m), res = hazards.product.name, hazards.product.cell_centres_xy_m(), hazards.product.resolution_m
    rows, cols = np.nonzero(ground)
    if rows.size == 0:
        raise InputError(name, f"no drivable ground in the {kind} region: the hazard map blocks all of it")
    allows = GroundLookup(ground, res, path_cfg.lookahead_m + path_cfg.waypoint_spacing_m)
    wanted = max(cfg.count, int(np.ceil(cfg.count * cfg.candidate_factor)))
    candidates, attempts = [], 0
    # Patience, not a fixed budget: give up once successes run below 1 per
    # attempts_per_route tries, so that a hopeless map fails fast.
    while len(candidates) < wanted and attempts < path_cfg.attempts_per_route * (len(candidates) + 1):
        attempts += 1
        cell = rng.integers(rows.size)
        start = np.round([x_m[cols[cell]], y_m[rows[cell]]], 4)
        yaw = free_start_yaw(start, allows, res, path_cfg, rng)
        if yaw is None:
            continue
        length_m = rng.uniform(cfg.length_min_m, cfg.length_max_m)
        path = grow_path(start, yaw, length_m, allows, res, path_cfg, rng)
        if polyline_length_m(path) >= cfg.length_min_m - 1e-6:
            candidates.append((path, yaw))
    if len(candidates) < cfg.count:
        raise InputError(
            name,
            f"too little drivable ground: {len(candidates)} of {cfg.count} {kind} routes "
            f">= {cfg.length_min_m} m in {attempts} tries on {rows.size * res**2:.0f}"
            " m^2 of free ground; lower the count or length, or relax the hazard limits",
        )
    return candidates


def select_by_coverage(unit_lengths: np.ndarray, target_share: np.ndarray, count: int) -> np.ndarray:
    """Greedily pick `count` rows of (candidates, units) lengths whose running sum has
    unit shares closest (L1) to the target; indices in candidate order."""
    chosen, total = [], np.zeros(unit_lengths.shape[1])
    available = np.ones(len(unit_lengths), dtype=bool)
    for _ in range(count):
        trial = total[None, :] + unit_lengths
        error = np.abs(trial / trial.sum(axis=1, keepdims=True) - target_share[None, :]).sum(axis=1)
        pick = int(np.argmin(np.where(available, error, np.inf)))
        chosen.append(pick)
        available[pick], total = False, trial[pick]
    return np.sort(chosen)


def plan_region(
    hazards: HazardMap, box_m: list, cfg: SegmentConfig, path_cfg: PathConfig, rng: np.random.Generator, kind: str
) -> tuple[list, np.ndarray]:
    """(waypoints, start yaw, unit lengths) of the routes kept for one region, those
    candidates whose summed unit lengths best match the units' drivable share; and
    that share."""
    ground = region_ground(hazards, box_m)
    candidates = grow_candidates(hazards, ground, cfg, path_cfg, rng, kind)
    lengths = np.array([unit_lengths_m(path, hazards) for path, _yaw in candidates])
    counts = unit_cell_counts(hazards.product.classes, ground)
    share = counts / counts.sum()
    keep = select_by_coverage(lengths, share, cfg.count)
    return [(candidates[i][0], candidates[i][1], lengths[i]) for i in keep], share


def make_route(route_id: str, base_route_id: str, split: str, planned: tuple, speed_mps: float) -> Route:
    path, yaw, unit_lengths = planned
    return Route(
        route_id,
        base_route_id,
        split,
        path,
        float(yaw),
        float(speed_mps),
        polyline_length_m(path),
        as_unit_dict(unit_lengths),
    )


def val_count(count: int, val_fraction: float) -> int:
    """Segments held out for validation: the rounded share, at least 1 and at most count - 1."""
    held_out = int(round(val_fraction * count))
    if val_fraction > 0 and count >= 2:
        held_out = min(max(held_out, 1), count - 1)
    return held_out


def val_by_coverage(planned: list, share: np.ndarray, cfg: SegmentConfig) -> np.ndarray:
    """Val among the training ground's segments: whole routes (never frames), those
    whose units best match the drivable share, so train and val both stay representative."""
    is_val = np.zeros(len(planned), dtype=bool)
    held_out = val_count(len(planned), cfg.val_fraction)
    if held_out:
        is_val[select_by_coverage(np.array([item[2] for item in planned]), share, held_out)] = True
    return is_val


def training_routes(
    terrain: str, planned: list, is_val: np.ndarray, cfg: SegmentConfig, rng: np.random.Generator
) -> list:
    """Training and val segments, every listed speed equally often (shuffled)."""
    count = len(planned)
    speeds = rng.permutation(np.resize(np.asarray(cfg.speeds_mps, dtype=np.float64), count))
    return [
        make_route(f"{terrain}-seg{k:04d}", f"{terrain}-seg{k:04d}", "val" if is_val[k] else "train", item, speeds[k])
        for k, item in enumerate(planned)
    ]


def fixed_test_routes(terrain: str, planned: list, cfg: SegmentConfig) -> list:
    """Fixed test routes, each driven once at every configured speed."""
    return [
        make_route(f"{terrain}-test{k:02d}-{speed:.2f}mps", f"{terrain}-test{k:02d}", "test", item, speed)
        for k, item in enumerate(planned)
        for speed in cfg.speeds_mps
    ]


def split_coverage(routes: list) -> dict:
    """Per split, each unit's share of the split's summed route length."""
    out = {}
    for split in SPLITS:
        lengths = sum(
            (np.array([r.unit_coverage[u] for u in TERRAIN_UNITS]) * r.length_m for r in routes if r.split == split),
            np.zeros(len(TERRAIN_UNITS)),
        )
        out[split] = as_unit_dict(lengths)
    return out


def plan_routes(product: TerrainProduct, cfg, seed: int, hazards: HazardMap | None = None) -> RoutePlan:
    """Training/val segments outside the test strip and guard band (val in its own strip
    when there is one), fixed test routes inside it; the same seed gives the same plan.
    `cfg`: RouteConfig or `routes` node."""
    cfg = as_route_config(cfg)
    hazards = hazards if hazards is not None else hazard_map(product, cfg.hazards)
    boxes = region_boxes_m(product, cfg.regions)
    for kind in ("training", "test", "val"):
        if kind in boxes and (boxes[kind][1] <= boxes[kind][0] or boxes[kind][3] <= boxes[kind][2]):
            raise InputError(
                product.name,
                f"the {kind} region is empty: map {product.extent_m} m too small for regions {asdict(cfg.regions)}",
            )
    share = {}
    if "val" in boxes:  # a validation strip: val segments held out in space, as test is
        n_val = val_count(cfg.training.count, cfg.training.val_fraction)
        training, share["training"] = plan_region(
            hazards,
            boxes["training"],
            replace(cfg.training, count=cfg.training.count - n_val),
            cfg.path,
            route_rng(seed, product.name, "training"),
            "training",
        )
        val, share["val"] = plan_region(
            hazards,
            boxes["val"],
            replace(cfg.training, count=n_val),
            cfg.path,
            route_rng(seed, product.name, "val"),
            "val",
        )
        segments, is_val = training + val, np.r_[np.zeros(len(training), bool), np.ones(len(val), bool)]
    else:
        segments, share["training"] = plan_region(
            hazards, boxes["training"], cfg.training, cfg.path, route_rng(seed, product.name, "training"), "training"
        )
        is_val = val_by_coverage(segments, share["training"], cfg.training)
    test, share["test"] = plan_region(
        hazards, boxes["test"], cfg.test, cfg.path, route_rng(seed, product.name, "test"), "test"
    )
    routes = training_routes(
        product.name, segments, is_val, cfg.training, route_rng(seed, product.name, "speeds")
    ) + fixed_test_routes(product.name, test, cfg.test)
    share = {name: as_unit_dict(values) for name, values in share.items()}
    return RoutePlan(product.name, int(seed), boxes, share, split_coverage(routes), asdict(cfg), routes)


SPLIT_COLOURS = {"train": "tab:blue", "val": "tab:orange", "test": "magenta"}


def save_route_figure(
    product: TerrainProduct, plan: RoutePlan, path: str | Path, hazards: HazardMap | None = None
) -> Path:
    """Hillshade with blocked cells in red, the region boxes and every route by split
    (reports/figures/routes_<terrain>.png); hazards rebuilt from the plan's config if None."""
    from matplotlib.colors import ListedColormap
    from matplotlib.patches import Rectangle

    from marstrav.terrain.figure import hillshade

    plt = pyplot()

    if hazards is None:
        hazards = hazard_map(product, HazardConfig(**plan.config["hazards"]))
    width, height = product.extent_m
    extent = (-width / 2, width / 2, -height / 2, height / 2)
    fig, ax = plt.subplots(figsize=(9, 9.6), constrained_layout=True)
    ax.imshow(hillshade(product.elevation_m, product.resolution_m), cmap="gray", extent=extent)
    ax.imshow(
        np.ma.masked_where(hazards.free, np.ones(hazards.free.shape)),
        cmap=ListedColormap(["red"]),
        alpha=0.35,
        extent=extent,
    )
    for name, style in (
        ("test", dict(ec="magenta", ls="--")),
        ("guard", dict(ec="white", hatch="//", ls=":")),
        ("val", dict(ec="tab:orange", ls="--")),
        ("val_guard", dict(ec="white", hatch="//", ls=":")),
    ):
        if name not in plan.regions_m:
            continue
        x0, x1, y0, y1 = plan.regions_m[name]
        ax.add_patch(Rectangle((x0, y0), x1 - x0, y1 - y0, fill=False, lw=1.2, **style))
    drawn = set()
    for route in plan.routes:
        if route.base_route_id in drawn:
            continue
        drawn.add(route.base_route_id)
        xy = route.waypoints_xy_m
        ax.plot(xy[:, 0], xy[:, 1], color=SPLIT_COLOURS[route.split], lw=1.1)
        ax.plot(xy[0, 0], xy[0, 1], "o", color=SPLIT_COLOURS[route.split], ms=2.5)
    for split, colour in SPLIT_COLOURS.items():
        ax.plot([], [], color=colour, label=f"{split} ({len({r.base_route_id for r in plan.routes_in(split)})})")
    ax.legend(loc="upper left", fontsize=8)
    ax.set_xlabel("x east [m]")
    ax.set_ylabel("y north [m]")
    rows = [
        f"{u:>8}: map {plan.unit_share_drivable['training'][u]:.2f} train "
        f"{plan.unit_coverage['train'][u]:.2f} | map {plan.unit_share_drivable['test'][u]:.2f} "
        f"test {plan.unit_coverage['test'][u]:.2f}"
        for u in TERRAIN_UNITS
    ]
    ax.set_title(
        f"routes on '{plan.terrain}' (seed {plan.seed}); red: blocked; unit shares, drivable map vs routes:\n"
        + "\n".join(rows),
        fontsize=8,
        family="monospace",
        loc="left",
    )
    return save_png(fig, path, dpi=110)
