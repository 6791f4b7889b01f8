"""The simulate stage: plan routes on a terrain, drive each one, one bag per segment.

    data/bags/<terrain>/routes.json        the route plan (deterministic from the seed)
    data/bags/<terrain>/<route_id>/        one ROS 2 bag (MCAP) per segment
    data/bags/<terrain>/results/<id>.json  each segment's outcome (ok, or failed + reason)
    data/bags/<terrain>/manifest.json      every bag with terrain, route, speed, split

Segments shard by index (``collect.shard.index`` of ``collect.shard.count``, e.g. over a
Hydra launcher) and run in parallel processes (``collect.n_jobs``). A bag appears only
when complete and a finished segment is skipped on rerun, so an interrupted run
resumes. Every segment's noise seed depends on the seed and route id only, so the
bags do not depend on sharding.
"""

from __future__ import annotations

import errno
import json
import logging
import os
import shutil
from dataclasses import asdict
from pathlib import Path

from omegaconf import DictConfig, OmegaConf

from marstrav.errors import InputError
from marstrav.io.files import write_json
from marstrav.io.manifest import Manifest, manifest_from_dict, read_manifest, write_manifest
from marstrav.layout import Layout
from marstrav.selection import selected_terrain_names
from marstrav.sim.configs import sim_configs  # noqa: F401 - re-exported

log = logging.getLogger(__name__)
_WRITE_ERRNOS = (errno.ENOSPC, errno.EDQUOT, errno.EROFS, errno.EACCES)


def plan_for_terrain(cfg: DictConfig, name: str):
    """The route plan of one terrain, written to routes.json (same bytes each time)."""
    from marstrav.sim.routes import RoutePlan, plan_routes, save_route_figure
    from marstrav.terrain.dtm import read_terrain

    layout = Layout.from_paths(cfg.paths)
    product = read_terrain(layout.terrain_dir(name))
    plan = plan_routes(product, cfg.routes, seed=int(cfg.seed))
    plan.to_json(layout.routes_plan(name))
    save_route_figure(product, plan, layout.figure(f"routes_{product.name}"))
    return RoutePlan.from_json(layout.routes_plan(name))


def shard_routes(routes: list, index: int, count: int) -> list:
    """Every `count`-th route from `index`, in route-id order."""
    if not 0 <= index < count:
        raise InputError(None, f"collect.shard.index={index} must be in [0, {count})")
    ordered = sorted(routes, key=lambda r: r.route_id)
    return ordered[index::count]


_WORLDS: dict = {}  # per worker process: the last two terrains' worlds


def _world(terrain_dir: str, sim, rover_cfg, sensors):
    """Build a terrain's world once per worker process (the configs are fixed for a run)."""
    from marstrav.sim.rover import build_rover_world
    from marstrav.terrain.dtm import read_terrain

    key = (terrain_dir, repr((sim, rover_cfg, sensors)))
    if key not in _WORLDS:
        if len(_WORLDS) >= 2:
            _WORLDS.pop(next(iter(_WORLDS)))
        world, rover = build_rover_world(read_terrain(Path(terrain_dir)), sim, rover_cfg, sensors)
        _WORLDS[key] = world, rover, sensors
    return _WORLDS[key]


def _drive_one(terrain_dir: str, configs: tuple, collect, topics: dict, route: dict, seed: int, bag_path: str) -> dict:
    """Worker: one segment -> bag + result dict (runs in a joblib process)."""
    import numpy as np

    from marstrav.io.bags import Topics
    from marstrav.sim.collect import drive_route
    from marstrav.sim.routes import Route

    world, rover, sensors = _world(terrain_dir, *configs)
    route = Route(**{**route, "waypoints_xy_m": np.asarray(route["waypoints_xy_m"], dtype=float)})
    result = drive_route(world, rover, sensors, route, Topics(**topics), collect, seed, Path(bag_path))
    return {**result.to_dict(), "wall_time_s": result.wall_time_s}


def remove_partial_bags(out_dir: Path, routes: list) -> int:
    """Delete the ``.<segment>.partial-*`` folders (io.bag_writer) of these routes; their count.

    Only this shard's routes: shards launched side by side share `out_dir`, and another
    shard's partial folder is a bag being written.
    """
    partial = sorted(p for r in routes for p in out_dir.glob(f".{r.route_id}.partial-*")) if out_dir.is_dir() else []
    for folder in partial:
        shutil.rmtree(folder, ignore_errors=True)
    if partial:
        log.info("removed %d unfinished bag folders of an interrupted run in %s", len(partial), out_dir)
    return len(partial)


def _pending(routes: list, layout: Layout, terrain: str) -> list:
    """Routes without a result; a bag without its result (crash between the two) is redone."""
    todo = []
    for route in routes:
        if layout.segment_result(terrain, route.route_id).is_file():
            continue
        shutil.rmtree(layout.bag(terrain, route.route_id), ignore_errors=True)
        todo.append(route)
    return todo


def collect_terrain(cfg: DictConfig, name: str) -> dict:
    """Plan, shard and drive the segments of one terrain; returns the stage metrics."""
    from joblib import Parallel, delayed
    from tqdm import tqdm

    layout = Layout.from_paths(cfg.paths)
    terrain_dir, out_dir = layout.terrain_dir(name), layout.bags_dir(name)
    sim, rover, sensors, collect = sim_configs(cfg)
    plan = plan_for_terrain(cfg, name)
    mine = shard_routes(plan.routes, int(cfg.collect.shard.index), int(cfg.collect.shard.count))
    todo = _pending(mine, layout, name)
    remove_partial_bags(out_dir, todo)
    log.info(
        "terrain %s: %d segments planned, %d in this shard, %d to drive", name, len(plan.routes), len(mine), len(todo)
    )
    container = OmegaConf.to_container(cfg, resolve=True)
    topics = {k: v for k, v in container["topics"].items() if not k.startswith("_")}
    jobs = (
        delayed(_drive_one)(
            str(terrain_dir),
            (sim, rover, sensors),
            collect,
            topics,
            _route_dict(r),
            int(cfg.seed),
            str(layout.bag(name, r.route_id)),
        )
        for r in todo
    )
    wall_s = sim_s = 0.0
    try:
        for result in tqdm(
            Parallel(n_jobs=int(cfg.collect.n_jobs), return_as="generator_unordered")(jobs),
            total=len(todo),
            desc=f"simulate {name}",
            unit="segment",
        ):
            wall_s += result.pop("wall_time_s")
            sim_s += result["sim_time_s"]
            write_json(layout.segment_result(name, result["route_id"]), result)
            if result["status"] != "ok":
                log.warning("segment %s failed: %s", result["route_id"], result["reason"])
    except BaseException as err:
        # joblib has stopped its workers by now: what they left half-written goes too.
        remove_partial_bags(out_dir, todo)
        if isinstance(err, OSError) and err.errno in _WRITE_ERRNOS:  # disk full, read-only, ...
            raise InputError(err.filename or out_dir, f"cannot write the bags: {os.strerror(err.errno)}") from None
        raise
    manifest = write_manifest_if_complete(plan, layout, name)
    return {
        "segments_planned": len(plan.routes),
        "segments_driven": len(todo),
        "segments_ok": len(manifest.ok_segments()) if manifest else None,
        "segments_failed": len(manifest.segments) - len(manifest.ok_segments()) if manifest else None,
        "sim_time_driven_s": round(sim_s, 2),
        "wall_time_s_per_process": round(wall_s, 2),
        "real_time_factor_per_process": round(sim_s / wall_s, 2) if wall_s else None,
    }


def _route_dict(route) -> dict:
    out = asdict(route)
    out["waypoints_xy_m"] = route.waypoints_xy_m.tolist()
    return out


def write_manifest_if_complete(plan, layout: Layout, terrain: str) -> Manifest | None:
    """manifest.json once every planned segment has a result (the last shard writes it)."""
    entries = []
    for route in sorted(plan.routes, key=lambda r: r.route_id):
        result_path = layout.segment_result(terrain, route.route_id)
        if not result_path.is_file():
            log.info("manifest for %s waits for the other shards (%s missing)", terrain, route.route_id)
            return None
        result = json.loads(result_path.read_text())
        entries.append(
            {
                "terrain": terrain,
                "route_id": route.route_id,
                "base_route_id": route.base_route_id,
                "split": route.split,
                "speed_mps": route.speed_mps,
                "length_m": route.length_m,
                "unit_coverage": route.unit_coverage,
                "bag": route.route_id if result["status"] == "ok" else None,
                **result,
            }
        )
    summary = plan.to_dict()
    path = layout.manifest(terrain)
    manifest = manifest_from_dict(
        {
            "terrain": terrain,
            "unit_coverage": summary["unit_coverage"],
            "unit_share_drivable": summary["unit_share_drivable"],
            "segments": entries,
        },
        path,
    )
    write_manifest(path, manifest)
    return manifest


def run_simulate_stage(cfg: DictConfig) -> dict[str, dict]:
    """Collect every selected terrain; each gets reports/metrics/simulate_<name>.json."""
    import time

    results = {}
    for name in selected_terrain_names(cfg):
        started = time.perf_counter()
        metrics = collect_terrain(cfg, name)
        _draw_a_segment(cfg, name)
        metrics["duration_s"] = round(time.perf_counter() - started, 2)
        write_json(Layout.from_paths(cfg.paths).metrics(f"simulate_{name}"), metrics)
        results[name] = metrics
    return results


def _draw_a_segment(cfg: DictConfig, name: str) -> None:
    """reports/figures/sim_<terrain>.png from the first recorded bag, once complete."""
    from hydra.utils import instantiate

    from marstrav.sim.figure import save_sensor_figure

    layout = Layout.from_paths(cfg.paths)
    if not layout.manifest(name).is_file():
        return
    ok = read_manifest(layout.manifest(name)).ok_segments()
    if ok:
        save_sensor_figure(
            layout.bag(name, ok[0].bag),
            instantiate(cfg.topics),
            layout.figure(f"sim_{name}"),
            f"{name}: segment {ok[0].route_id}",
        )
