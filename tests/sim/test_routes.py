"""Route planner: hazard rules on hand-built DTMs, and the plan's guarantees checked
independently (rock clearance, slope, regions, speeds, split, coverage, seeds)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from hydra.errors import ConfigCompositionException
from hydra.utils import instantiate

from marstrav.config import compose
from marstrav.errors import InputError
from marstrav.sim.hazards import GroundLookup, HazardConfig, RegionConfig, hazard_map, region_boxes_m
from marstrav.sim.routes import (
    RouteConfig,
    RoutePlan,
    as_route_config,
    plan_routes,
    save_route_figure,
    select_by_coverage,
)
from marstrav.terrain.craters import crater_profile_m
from marstrav.terrain.product import TERRAIN_UNITS, TerrainProduct

SPEEDS_MPS = [0.3, 0.6, 0.9]


def product_from(
    elevation_m: np.ndarray, resolution_m: float, rocks=None, classes=None, name: str = "handmade"
) -> TerrainProduct:
    rows, cols = elevation_m.shape
    return TerrainProduct(
        name,
        elevation_m.astype(np.float32),
        resolution_m,
        np.zeros((rows, cols, 3), np.uint8),
        np.zeros((rows, cols), np.uint8) if classes is None else classes,
        np.zeros((0, 4)) if rocks is None else np.asarray(rocks, dtype=np.float64),
    )


def grid_xy_m(size: int, resolution_m: float) -> tuple[np.ndarray, np.ndarray]:
    centres = (np.arange(size) + 0.5 - size / 2) * resolution_m
    return np.meshgrid(centres, -centres)  # rows run north to south


def no_border(**changes) -> HazardConfig:
    return HazardConfig(border_margin_m=0.0, **changes)


# --- hazard map on hand-built DTMs ---------------------------------------------------


@pytest.mark.parametrize("slope_deg, blocked", [(16.0, True), (14.0, False)])
def test_tilted_plane_is_all_blocked_above_the_slope_limit_and_all_free_below(slope_deg, blocked):
    x, y = grid_xy_m(120, 0.1)
    azimuth = np.radians(30.0)  # tilt along a diagonal: both plane components count
    z = np.tan(np.radians(slope_deg)) * (x * np.cos(azimuth) + y * np.sin(azimuth))
    hazards = hazard_map(product_from(z + 100.0, 0.1), no_border(max_slope_deg=15.0))
    assert hazards.slope_deg == pytest.approx(np.full(z.shape, slope_deg), abs=1e-3)
    assert hazards.roughness_m.max() < 1e-3  # a plane is smooth
    # The 0.3 m step window is 5 cells (0.4 m across) at 0.1 m; a plane spans 0.4 (|cos| + |sin|) tan(slope).
    step_m = 0.4 * (np.cos(azimuth) + np.sin(azimuth)) * np.tan(np.radians(slope_deg))
    assert hazards.step_m == pytest.approx(np.full(z.shape, step_m), abs=1e-4)
    assert (~hazards.free).all() if blocked else hazards.free.all()


def test_rock_body_blocks_cells_within_clearance_and_frees_one_cell_beyond():
    resolution_m, clearance_m, half_width_m = 0.1, 0.5, 0.4
    rock = [0.05, 0.05, 1.0, 0.5]  # centred on a cell, edge 0.5 m from it
    x, y = grid_xy_m(80, resolution_m)
    hazards = hazard_map(
        product_from(np.zeros((80, 80)), resolution_m, rocks=[rock]),
        no_border(rock_clearance_m=clearance_m, rover_half_width_m=half_width_m),
    )
    edge_m = np.hypot(x - 0.05, y - 0.05) - 0.5
    near = edge_m < clearance_m + half_width_m
    assert near.sum() > 100 and not hazards.free[near].any()
    assert hazards.free[edge_m >= clearance_m + half_width_m + resolution_m].all()
    # Along the row through the centre: edge distances 0.9 m blocked, 1.0 m free.
    row = int(np.argmin(np.abs(y[:, 0] - 0.05)))
    cols = {round(float(d), 6): bool(free) for d, free in zip(edge_m[row], hazards.free[row])}
    assert (cols[0.9], cols[1.0]) == (False, True)
    assert hazards.rock_edge_distance_m[row, np.argmin(np.abs(x[0] - 1.05))] == pytest.approx(0.5)


def test_step_blocks_the_rover_half_width_around_it():
    resolution_m, half_width_m = 0.05, 0.4
    x, _y = grid_xy_m(160, resolution_m)
    z = np.where(x > 0.0, 0.2, 0.0)  # a 0.2 m ledge along x = 0, flat on either side
    hazards = hazard_map(
        product_from(z, resolution_m),
        no_border(max_step_m=0.15, rover_half_width_m=half_width_m, max_roughness_m=1.0, max_slope_deg=90.0),
    )
    assert hazards.step_m.max() == pytest.approx(0.2, abs=1e-6)
    # Step cells lie within half the 0.3 m window of x = 0; the rover keeps its half width from them.
    assert np.abs(x[hazards.step_m > 0.15]).max() < 0.175
    assert not hazards.free[:, np.abs(x[0]) < half_width_m + 0.125].any()
    assert hazards.free[:, np.abs(x[0]) > half_width_m + 0.175].all()


def test_nodata_is_blocked_with_the_footprint_around_it():
    x, y = grid_xy_m(100, 0.1)
    z = np.zeros((100, 100))
    z[np.hypot(x, y) < 1.0] = np.nan
    hazards = hazard_map(product_from(z, 0.1), no_border(rover_half_width_m=0.4, slope_window_m=0.8))
    assert not hazards.free[np.hypot(x, y) < 1.35].any()
    assert hazards.free[np.hypot(x, y) > 1.6].all()


def test_crater_wall_is_blocked_and_its_flat_surroundings_free():
    x, y = grid_xy_m(200, 0.1)
    r = np.hypot(x, y)
    z = crater_profile_m(r, 8.0)  # walls reach 2 d / R = 38 deg at the rim
    hazards = hazard_map(product_from(z, 0.1), no_border(max_slope_deg=15.0))
    wall = (r > 3.4) & (r < 3.9)
    assert not hazards.free[wall].any()
    assert hazards.free[r > 8.5].all()


def test_fast_ground_lookup_agrees_with_the_hazard_map():
    rng = np.random.default_rng(0)
    mask = rng.random((60, 80)) < 0.5
    hazards = hazard_map(product_from(np.zeros((60, 80)), 0.1), no_border())
    x, y = rng.uniform(-5.0, 5.0, 5000), rng.uniform(-4.0, 4.0, 5000)  # up to 1 m off the map
    assert np.array_equal(GroundLookup(mask, 0.1, reach_m=1.0)(x, y), hazards.lookup(mask, x, y))


# --- the plan on a procedural terrain -------------------------------------------------


def route_cfg(*overrides: str) -> RouteConfig:
    """conf/routes/default.yaml, whether or not conf/config.yaml lists the group yet."""
    try:
        cfg = compose(["experiment=smoke", "routes=default", *overrides])
    except ConfigCompositionException:
        cfg = compose(["experiment=smoke", "+routes=default", *overrides])
    return as_route_config(cfg.routes)


def with_training_count(cfg: RouteConfig, count: int) -> RouteConfig:
    return dataclasses.replace(cfg, training=dataclasses.replace(cfg.training, count=count))


@pytest.fixture(scope="module")
def default_cfg() -> RouteConfig:
    return route_cfg()


@pytest.fixture(scope="module")
def rocky():
    # The planner's geometry on a small map; unit roughness off: on the 24 m smoke map its
    # bumps leave the test strip too little room for 8 test routes of the default config.
    cfg = compose(["experiment=smoke", "terrains.rocky.roughness=null"])
    return instantiate(cfg.terrains.rocky, name="rocky").build()


@pytest.fixture(scope="module")
def planned(rocky, default_cfg):
    cfg = with_training_count(default_cfg, 12)
    hazards = hazard_map(rocky, cfg.hazards)
    return cfg, hazards, plan_routes(rocky, cfg, seed=0, hazards=hazards)


def all_waypoints(routes) -> np.ndarray:
    return np.concatenate([r.waypoints_xy_m for r in routes])


def test_routes_keep_the_clearance_from_every_large_rock(rocky, planned):
    cfg, _hazards, plan = planned
    assert len(rocky.rocks) >= 5
    points = all_waypoints(plan.routes)
    edge_m = (
        np.hypot(points[:, None, 0] - rocky.rocks[None, :, 0], points[:, None, 1] - rocky.rocks[None, :, 1])
        - rocky.rocks[None, :, 2] / 2
    )
    assert edge_m.min() >= cfg.hazards.rock_clearance_m + cfg.hazards.rover_half_width_m


def plane_fit_slope_deg(product: TerrainProduct, x_m: float, y_m: float, window_m: float) -> float:
    """Least-squares plane over the DTM cells within the window around the point's cell."""
    row_f, col_f = product.xy_to_rowcol(x_m, y_m)
    row, col = int(np.floor(row_f + 0.5)), int(np.floor(col_f + 0.5))
    half = int(np.floor(window_m / product.resolution_m / 2 + 0.5 + 1e-9))
    rows, cols = np.mgrid[row - half : row + half + 1, col - half : col + half + 1]
    z = product.elevation_m[rows, cols].astype(np.float64).ravel()
    design = np.column_stack(
        [np.ones(z.size), cols.ravel() * product.resolution_m, rows.ravel() * product.resolution_m]
    )
    _a, b, c = np.linalg.lstsq(design, z, rcond=None)[0]
    return float(np.degrees(np.arctan(np.hypot(b, c))))


def test_routes_stay_under_the_slope_limit_measured_on_the_dtm(rocky, planned):
    cfg, hazards, plan = planned
    limit = cfg.hazards.max_slope_deg
    assert hazards.slope_deg.max() > limit + 5  # the terrain has crater walls to avoid
    slopes = [plane_fit_slope_deg(rocky, x, y, cfg.hazards.slope_window_m) for x, y in all_waypoints(plan.routes)]
    assert max(slopes) <= limit


def crater_field() -> TerrainProduct:
    """24 m of flat ground with nine 4 m fresh craters (walls up to 38 deg)."""
    x, y = grid_xy_m(240, 0.1)
    z = sum(crater_profile_m(np.hypot(x - cx - cy / 14, y - cy), 4.0) for cx in (-7, 0, 7) for cy in (-7, 0, 7))
    return product_from(z, 0.1, classes=(x > -3).astype(np.uint8) + 1, name="craters")


def slope_only(cfg: RouteConfig, max_slope_deg: float) -> RouteConfig:
    """Step and roughness limits lifted, so that only the slope rule keeps routes out."""
    hazards = dataclasses.replace(cfg.hazards, max_slope_deg=max_slope_deg, max_roughness_m=9.0, max_step_m=9.0)
    return dataclasses.replace(with_training_count(cfg, 6), hazards=hazards)


def winding(cfg: RouteConfig) -> RouteConfig:
    """Paths that may turn at 2.5 m radius (the default keeps 10 m, to spare the labels
    skid-steer scrubbing): a small crater field needs them to weave at all."""
    return dataclasses.replace(
        cfg, path=dataclasses.replace(cfg.path, min_turn_radius_m=2.5, curvature_wander_per_m=0.1)
    )


def test_routes_weave_between_crater_walls_under_the_slope_limit(default_cfg):
    craters, window_m = crater_field(), default_cfg.hazards.slope_window_m
    default_cfg = winding(default_cfg)
    plan = plan_routes(craters, slope_only(default_cfg, 15.0), seed=0)
    slopes = [plane_fit_slope_deg(craters, x, y, window_m) for x, y in all_waypoints(plan.routes)]
    assert max(slopes) <= 15.0
    # Without the limit the same plan drives through the walls: the rule is what kept it out.
    reckless = plan_routes(craters, slope_only(default_cfg, 90.0), seed=0)
    slopes = [plane_fit_slope_deg(craters, x, y, window_m) for x, y in all_waypoints(reckless.routes)]
    assert np.mean(np.array(slopes) > 15.0) > 0.1


def test_test_routes_never_enter_training_ground_and_back(planned):
    _cfg, _hazards, plan = planned
    assert plan.regions_m["test"] == [6.0, 12.0, -12.0, 12.0]  # east quarter of 24 m
    assert plan.regions_m["guard"] == [2.0, 6.0, -12.0, 12.0]  # 4 m guard band
    training_x = all_waypoints(plan.routes_in("train") + plan.routes_in("val"))[:, 0]
    test_x = all_waypoints(plan.routes_in("test"))[:, 0]
    assert training_x.max() < 2.0 and test_x.min() > 6.0


def test_validation_strip_boxes_worked_by_hand():
    """40 m map, test strip a quarter (10 m) east, val 15 % (6 m) west, 4 m guards."""
    product = product_from(np.zeros((80, 80)), 0.5)
    boxes = region_boxes_m(product, RegionConfig(test_fraction=0.25, val_fraction=0.15, guard_band_m=4.0))
    assert boxes == {
        "test": [10.0, 20.0, -20.0, 20.0],
        "guard": [6.0, 10.0, -20.0, 20.0],
        "val": [-20.0, -14.0, -20.0, 20.0],
        "val_guard": [-14.0, -10.0, -20.0, 20.0],
        "training": [-10.0, 6.0, -20.0, 20.0],
    }
    north = region_boxes_m(product, RegionConfig(test_side="north", test_fraction=0.25, val_fraction=0.15))
    assert north["val"] == [-20.0, 20.0, -20.0, -14.0] and north["training"] == [-20.0, 20.0, -10.0, 6.0]
    with pytest.raises(ValueError, match="leaves no training ground"):
        RegionConfig(test_fraction=0.5, val_fraction=0.5)


def test_validation_strip_holds_the_val_segments_and_leaves_test_routes_alone(default_cfg):
    product = product_from(np.zeros((240, 240)), 0.25)  # flat 60 m map
    cfg = dataclasses.replace(
        with_training_count(default_cfg, 10), regions=dataclasses.replace(default_cfg.regions, val_fraction=0.2)
    )
    plan = plan_routes(product, cfg, seed=0)
    val_box, training_box = plan.regions_m["val"], plan.regions_m["training"]
    assert val_box == [-30.0, -18.0, -30.0, 30.0] and training_box == [-14.0, 11.0, -30.0, 30.0]
    val, train = plan.routes_in("val"), plan.routes_in("train")
    assert (len(val), len(train)) == (2, 8)  # val_fraction 0.2 of 10 segments
    assert all_waypoints(val)[:, 0].max() < -18.0
    train_x = all_waypoints(train)[:, 0]
    assert train_x.min() > -14.0 and train_x.max() < 11.0
    without = plan_routes(product, with_training_count(default_cfg, 10), seed=0)
    assert [r.to_dict() for r in plan.routes_in("test")] == [r.to_dict() for r in without.routes_in("test")]


def test_at_least_eight_test_routes_each_at_every_speed(planned):
    _cfg, _hazards, plan = planned
    speeds = {}
    for route in plan.routes_in("test"):
        speeds.setdefault(route.base_route_id, []).append(route.speed_mps)
        assert route.waypoints_xy_m.shape[1] == 2 and route.length_m >= 8.0
    assert len(speeds) >= 8
    assert all(sorted(v) == SPEEDS_MPS for v in speeds.values())
    same_geometry = {}
    for route in plan.routes_in("test"):
        same_geometry.setdefault(route.base_route_id, route.waypoints_xy_m)
        assert np.array_equal(same_geometry[route.base_route_id], route.waypoints_xy_m)


def test_split_is_by_route(planned):
    _cfg, _hazards, plan = planned
    ids = [r.route_id for r in plan.routes]
    assert len(ids) == len(set(ids))
    split_of = {}
    for route in plan.routes:
        assert split_of.setdefault(route.base_route_id, route.split) == route.split
    assert sum(s == "val" for s in split_of.values()) == 2  # round(0.2 * 12)
    assert sum(s == "train" for s in split_of.values()) == 10
    assert all(r.speed_mps in SPEEDS_MPS for r in plan.routes)


def test_paths_are_smooth_with_bounded_curvature(planned):
    cfg, _hazards, plan = planned
    for route in plan.routes:
        xy = route.waypoints_xy_m
        steps_m = np.linalg.norm(np.diff(xy, axis=0), axis=1)
        assert steps_m.min() > 0.99 * cfg.path.waypoint_spacing_m - 2e-4
        assert steps_m.max() < cfg.path.waypoint_spacing_m + 2e-4
        # Menger curvature of consecutive triples: 2 sin(angle) / chord
        a, b = xy[1:-1] - xy[:-2], xy[2:] - xy[1:-1]
        cross = a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]
        curvature = (
            2
            * np.abs(cross)
            / (np.linalg.norm(a, axis=1) * np.linalg.norm(b, axis=1) * np.linalg.norm(xy[2:] - xy[:-2], axis=1))
        )
        assert curvature.max() <= 1.0 / cfg.path.min_turn_radius_m + 0.02
        heading = np.arctan2(xy[1, 1] - xy[0, 1], xy[1, 0] - xy[0, 0])
        assert abs(np.angle(np.exp(1j * (heading - route.start_yaw_rad)))) < 0.05


def recomputed_unit_lengths_m(product: TerrainProduct, xy: np.ndarray, pieces: int = 64) -> np.ndarray:
    """Each polyline segment cut into equal pieces, each piece's class at its midpoint."""
    t = (np.arange(pieces) + 0.5) / pieces
    points = xy[:-1, None, :] + t[None, :, None] * (xy[1:] - xy[:-1])[:, None, :]
    piece_m = np.repeat(np.linalg.norm(np.diff(xy, axis=0), axis=1) / pieces, pieces)
    row_f, col_f = product.xy_to_rowcol(points[..., 0].ravel(), points[..., 1].ravel())
    classes = product.classes[np.floor(row_f + 0.5).astype(int), np.floor(col_f + 0.5).astype(int)]
    return np.bincount(classes, weights=piece_m, minlength=len(TERRAIN_UNITS))


def test_unit_coverage_equals_a_recomputation_from_the_classes_map(rocky, planned):
    _cfg, hazards, plan = planned
    per_split = {split: np.zeros(len(TERRAIN_UNITS)) for split in ("train", "val", "test")}
    for route in plan.routes:
        lengths = recomputed_unit_lengths_m(rocky, route.waypoints_xy_m)
        assert route.length_m == pytest.approx(lengths.sum(), rel=1e-9)
        assert [route.unit_coverage[u] for u in TERRAIN_UNITS] == pytest.approx(lengths / lengths.sum(), abs=0.01)
        per_split[route.split] += lengths
    for split, lengths in per_split.items():
        assert [plan.unit_coverage[split][u] for u in TERRAIN_UNITS] == pytest.approx(lengths / lengths.sum(), abs=0.01)
    assert len({u for r in plan.routes for u, share in r.unit_coverage.items() if share > 0}) >= 3


def test_training_routes_cover_units_in_proportion_to_the_drivable_map(planned):
    _cfg, hazards, plan = planned
    x, _y = hazards.product.cell_centres_xy_m()
    ground = hazards.free & (x[None, :] < 2.0 - hazards.product.resolution_m / 2)
    share = np.bincount(hazards.product.classes[ground], minlength=4) / ground.sum()
    assert [plan.unit_share_drivable["training"][u] for u in TERRAIN_UNITS] == pytest.approx(share, abs=1e-9)
    lengths = sum(
        np.array([r.unit_coverage[u] for u in TERRAIN_UNITS]) * r.length_m
        for r in plan.routes_in("train") + plan.routes_in("val")
    )
    # Seed 0: the coverage-balanced pick is 0.047 off in L1 with the default straight
    # routes and 6 m unit patches on this 24 m map (0.034 with 4 m patches, 0.010 when
    # routes could turn at 2.5 m radius).
    assert np.abs(lengths / lengths.sum() - share).sum() < 0.06


def test_greedy_selection_matches_the_target_shares_by_hand():
    lengths = np.array([[10.0, 0.0], [0.0, 10.0], [5.0, 5.0]])
    assert select_by_coverage(lengths, np.array([0.5, 0.5]), 1).tolist() == [2]
    # then [15, 5] and [5, 15] are equally far (L1 0.5): the first wins
    assert select_by_coverage(lengths, np.array([0.5, 0.5]), 2).tolist() == [0, 2]
    assert select_by_coverage(lengths, np.array([1.0, 0.0]), 2).tolist() == [0, 2]


def test_same_seed_same_plan_other_seed_other_plan_and_json_round_trip(rocky, planned, tmp_path):
    cfg, hazards, plan = planned
    again = plan_routes(rocky, cfg, seed=0, hazards=hazards)
    assert again.to_dict() == plan.to_dict()
    other = plan_routes(rocky, cfg, seed=1, hazards=hazards)
    assert not np.array_equal(all_waypoints(other.routes), all_waypoints(plan.routes))
    loaded = RoutePlan.from_json(plan.to_json(tmp_path / "routes_rocky.json"))
    assert loaded.to_dict() == plan.to_dict()
    assert loaded.routes[0].waypoints_xy_m.dtype == np.float64
    first = plan.to_json(tmp_path / "a.json").read_bytes()
    assert first == again.to_json(tmp_path / "b.json").read_bytes()  # same bytes


def test_test_routes_do_not_change_with_the_training_count(rocky, planned):
    cfg, hazards, plan = planned
    fewer = plan_routes(rocky, with_training_count(cfg, 6), seed=0, hazards=hazards)
    assert [r.to_dict() for r in fewer.routes_in("test")] == [r.to_dict() for r in plan.routes_in("test")]


def test_route_figure_is_written(rocky, planned, tmp_path):
    _cfg, hazards, plan = planned
    path = save_route_figure(rocky, plan, tmp_path / "routes_rocky.png", hazards)
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and path.stat().st_size > 20_000


# --- bad input ------------------------------------------------------------------------


def test_too_small_map_is_an_input_error(default_cfg):
    product = product_from(np.zeros((120, 120)), 0.1, name="tiny")  # 12 m: 3 m of training ground
    with pytest.raises(InputError, match="too little drivable ground") as err:
        plan_routes(product, default_cfg, seed=0)
    assert err.value.source == "tiny"


def test_all_steep_map_is_an_input_error(default_cfg):
    x, _y = grid_xy_m(200, 0.1)
    with pytest.raises(InputError, match="no drivable ground in the training region"):
        plan_routes(product_from(np.tan(np.radians(25.0)) * x, 0.1, name="cliff"), default_cfg, seed=0)


def test_all_nodata_map_is_an_input_error(default_cfg):
    with pytest.raises(InputError, match="all nodata"):
        plan_routes(product_from(np.full((50, 50), np.nan), 0.1), default_cfg, seed=0)


def test_config_composes_and_a_typo_is_an_input_error(default_cfg):
    cfg = default_cfg
    assert cfg.test.speeds_mps == SPEEDS_MPS and cfg.test.count >= 8
    assert region_boxes_m(product_from(np.zeros((80, 80)), 0.5), cfg.regions)["test"] == [10.0, 20.0, -20.0, 20.0]
    with pytest.raises(InputError, match="routes config: .*unexpected keyword argument 'max_slop_deg'"):
        route_cfg("+routes.hazards.max_slop_deg=10")
    with pytest.raises(InputError, match="routes config: need 0 < length_min_m <= length_max_m"):
        route_cfg("routes.test.length_min_m=20")
