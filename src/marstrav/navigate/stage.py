"""The navigate stage: every start-goal pair driven once per costmap source, closed loop.

Steps:
1. pairs: seeded, in each terrain's test strip (`pairs.draw_pairs`, the route plan's
   test box and the hazard rules of conf/routes);
2. sources: the constant and geometric baselines fitted on the training split as the
   evaluate stage fits them, the oracle raster from the true DTM (`oracle.fit_oracle`),
   each trained variant named in ``navigate.sources`` from its best checkpoint;
3. drives: one per (pair, source), in ``collect.n_jobs`` processes; each writes its bag
   to ``<paths.data>/navigate/<terrain>/<pair>/<source>`` and measures its realised TC
   from that bag (`realised.realised_cost`);
4. outputs: ``<paths.data>/navigate/drives.json`` (`results.DriveRecord`),
   ``reports/navigation.md`` + ``.csv`` (`report`), ``reports/figures/navigation.png``
   (`figure`), ``reports/navigation.json`` (duration, successes; outside reports/metrics
   so that the table's report stage does not wait for the drives).

Everything goes to a staging folder renamed into place when every drive is done.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from omegaconf import DictConfig, OmegaConf

from marstrav.bev_grid import BevGrid
from marstrav.config_types import to_typed
from marstrav.configs.data import DatasetConfig
from marstrav.configs.evaluation import BootstrapConfig
from marstrav.configs.labels import LabelsConfig
from marstrav.configs.navigate import SOURCES, NavigateConfig
from marstrav.configs.odometry import OdometryConfig
from marstrav.errors import InputError
from marstrav.io.files import atomic_dir, write_json
from marstrav.layout import Layout
from marstrav.navigate.pairs import NavPair, draw_pairs
from marstrav.navigate.results import DriveRecord

log = logging.getLogger("marstrav")


@dataclass(frozen=True)
class SourceSpec:
    """A costmap source as a worker process rebuilds it (picklable)."""

    name: str
    kind: str  # constant | geometric | oracle | network
    value: object  # mean TC | GeometricCostmap dict | {terrain: OracleMap} | variant name


def navigate_dir(layout: Layout) -> Path:
    return layout.data / "navigate"


def stage_pairs(cfg: DictConfig, nav: NavigateConfig) -> list[NavPair]:
    """The pairs of every terrain, in terrain then pair order."""
    from marstrav.sim.hazards import hazard_map
    from marstrav.sim.routes import RoutePlan, as_route_config
    from marstrav.terrain.dtm import read_terrain

    layout, routes = Layout.from_paths(cfg.paths), as_route_config(cfg.routes)
    pairs = []
    for terrain in cfg.terrains:
        product = read_terrain(layout.terrain_dir(terrain))
        plan = RoutePlan.from_json(layout.routes_plan(terrain))
        p = nav.pairs
        pairs += draw_pairs(
            terrain,
            hazard_map(product, routes.hazards),
            plan.regions_m["test"],
            p.count_per_terrain,
            p.min_distance_m,
            p.max_distance_m,
            int(cfg.seed),
        )
    return pairs


def source_specs(cfg: DictConfig, nav: NavigateConfig, grid: BevGrid) -> list[SourceSpec]:
    """Each source of ``navigate.sources``, fitted or located once for every drive."""
    from marstrav.data.shards import ShardedDataset
    from marstrav.evaluation.baselines import ConstantPredictor, GeometricCostmap

    layout = Layout.from_paths(cfg.paths)
    variants = set(OmegaConf.to_container(cfg.variants).keys()) if "variants" in cfg else set()
    specs, train = [], None
    for name in nav.sources:
        if name not in SOURCES and name not in variants:
            raise InputError(
                None, f"navigate.sources: {name!r} is neither one of {SOURCES} nor a variant {sorted(variants)}"
            )
        if name in ("constant", "geometric") and train is None:
            train = ShardedDataset(layout.dataset, split="train")
        if name == "constant":
            specs.append(SourceSpec(name, "constant", float(ConstantPredictor(grid).fit(train).mean_tc)))
        elif name == "geometric":
            ridge = float(cfg.eval.baselines.geometric.plane_ridge_m2)
            specs.append(SourceSpec(name, "geometric", GeometricCostmap(grid, ridge).fit(train).to_dict()))
        elif name == "oracle":
            from marstrav.navigate.oracle import fit_oracle

            specs.append(SourceSpec(name, "oracle", fit_oracle(cfg)))
        else:
            checkpoint = layout.best_checkpoint(name)
            if not checkpoint.exists():
                raise InputError(checkpoint, f"no checkpoint of variant {name!r}: run `dvc repro train@{name}` first")
            specs.append(SourceSpec(name, "network", name))
    return specs


_WORKER: dict = {}  # per worker process: worlds and sources built once


def _source(spec: SourceSpec, terrain: str, grid: BevGrid, cfg_container: dict):
    from marstrav.navigate import sources as s

    # a network reads no terrain: one per process
    key = ("source", spec.name, None if spec.kind == "network" else terrain)
    if key in _WORKER:
        return _WORKER[key]
    if spec.kind == "constant":
        source = s.ConstantSource(grid, spec.value, spec.name)
    elif spec.kind == "geometric":
        from marstrav.evaluation.baselines import GeometricCostmap

        source = s.PredictorSource(grid, GeometricCostmap.from_dict(grid, spec.value), spec.name)
    elif spec.kind == "oracle":
        from marstrav.navigate.oracle import OracleSource

        source = OracleSource(grid, spec.value[terrain], spec.name)
    else:
        import torch

        from marstrav.predict.network import load_costmap_network

        torch.set_num_threads(1)  # one drive per process; results do not depend on the thread count
        cfg = OmegaConf.create(cfg_container)
        network = load_costmap_network(cfg, Layout.from_paths(cfg.paths).best_checkpoint(spec.value), spec.value)
        source = s.NetworkSource(grid, network, spec.name, needs_image=network.image_encoder is not None)
    _WORKER[key] = source
    return source


def _world(cfg_container: dict, terrain: str):
    key = ("world", terrain)
    if key not in _WORKER:
        from marstrav.sim.configs import sim_configs
        from marstrav.sim.rover import build_rover_world
        from marstrav.terrain.dtm import read_terrain

        cfg = OmegaConf.create(cfg_container)
        sim, rover_cfg, sensors, _collect = sim_configs(cfg)
        product = read_terrain(Layout.from_paths(cfg.paths).terrain_dir(terrain))
        world, rover = build_rover_world(product, sim, rover_cfg, sensors)
        _WORKER[key] = (world, rover, sensors)
    return _WORKER[key]


def drive_setup(cfg: DictConfig):
    from hydra.utils import instantiate

    from marstrav.data.build import build_context
    from marstrav.navigate.drive import DriveSetup
    from marstrav.sim.configs import sim_configs

    dataset = to_typed(cfg.dataset, DatasetConfig, "dataset")
    if dataset.image_hw is None:
        raise InputError(None, "navigate needs dataset.image_hw set: the frames are built before any bag exists")
    topics = instantiate(cfg.topics)
    build = build_context(cfg, [], topics)  # the dataset stage's frame settings; image_hw set, no bag read
    return DriveSetup(
        to_typed(cfg.navigate, NavigateConfig, "navigate"),
        sim_configs(cfg)[3],
        to_typed(cfg.odometry, OdometryConfig, "odometry"),
        build,
        build.grid,
        topics,
    )


def _drive_one(
    cfg_container: dict, pair: NavPair, spec: SourceSpec, networks: list[SourceSpec], bag_path: str, bag_rel: str
) -> dict:
    """Worker: one drive -> its bag and its DriveRecord as a dict.

    Every network of the run is loaded before the process first renders (the camera
    also imports triton first: `marstrav.sim.sensors.load_triton_before_egl`).
    """
    from marstrav.labels.normalize import TCNormalizer
    from marstrav.navigate.drive import decimated_path, drive_pair
    from marstrav.navigate.realised import realised_cost

    cfg = OmegaConf.create(cfg_container)
    setup = drive_setup(cfg)
    for network in networks:
        _source(network, pair.terrain, setup.grid, cfg_container)
    source = _source(spec, pair.terrain, setup.grid, cfg_container)
    world, rover, sensors = _world(cfg_container, pair.terrain)
    outcome = drive_pair(world, rover, sensors, pair, source, setup, int(cfg.seed), Path(bag_path))
    realised_tc, n_cells = None, 0
    if Path(bag_path).exists():
        try:
            cost = realised_cost(
                Path(bag_path),
                setup.topics,
                to_typed(cfg.labels, LabelsConfig, "labels"),
                setup.odometry,
                TCNormalizer.load(Layout.from_paths(cfg.paths).tc_normalizer),
                float(cfg.labels.pose_smoothing.bandwidth_s),
            )
            realised_tc, n_cells = cost.mean_tc, cost.n_cells
        except InputError as err:  # e.g. a drive too short to label
            log.warning("navigate %s/%s: no realised TC (%s)", pair.pair_id, spec.name, err)
    end = outcome.path_xy_m[-1]
    record = DriveRecord(
        terrain=pair.terrain,
        pair_id=pair.pair_id,
        source=spec.name,
        success=outcome.success,
        status=outcome.status,
        reason=outcome.reason,
        realised_tc=realised_tc,
        n_tc_cells=n_cells,
        path_length_m=round(outcome.path_length_m, 4),
        time_s=round(outcome.time_s, 3),
        straight_line_m=round(pair.straight_line_m, 4),
        final_goal_error_m=round(float(np.hypot(end[0] - pair.goal_xy_m[0], end[1] - pair.goal_xy_m[1])), 4),
        n_replans=outcome.n_replans,
        start_xy_m=tuple(round(v, 4) for v in pair.start_xy_m),
        goal_xy_m=tuple(round(v, 4) for v in pair.goal_xy_m),
        path_xy_m=[tuple(round(float(v), 3) for v in p) for p in decimated_path(outcome.path_xy_m)],
        bag=bag_rel,
    )
    return {"record": record.to_dict(), "wall_time_s": outcome.wall_time_s}


def run_navigate_stage(cfg: DictConfig) -> dict:
    """Drive every pair with every source; write the drives, the report and the figure."""
    from joblib import Parallel, delayed
    from tqdm import tqdm

    from marstrav.navigate.figure import save_navigation_figure
    from marstrav.navigate.report import write_navigation_report
    from marstrav.terrain.dtm import read_terrain

    started = time.perf_counter()
    layout = Layout.from_paths(cfg.paths)
    setup = drive_setup(cfg)  # every config error before any work
    nav = setup.navigate
    pairs = stage_pairs(cfg, nav)
    specs = source_specs(cfg, nav, setup.grid)
    container = OmegaConf.to_container(cfg, resolve=True)
    out_dir = navigate_dir(layout)
    with atomic_dir(out_dir) as staging:
        jobs, networks = [], [s for s in specs if s.kind == "network"]
        for pair in pairs:
            for spec in specs:
                rel = f"{pair.terrain}/{pair.pair_id}/{spec.name}"
                jobs.append(delayed(_drive_one)(container, pair, spec, networks, str(Path(staging) / rel), rel))
        results = list(
            tqdm(
                Parallel(n_jobs=int(cfg.collect.n_jobs), return_as="generator")(jobs),
                total=len(jobs),
                desc="navigate",
                unit="drive",
            )
        )
        drives = [DriveRecord.from_dict(r["record"]) for r in results]
        write_json(Path(staging) / "drives.json", {"drives": [d.to_dict() for d in drives]})
    bootstrap = to_typed(cfg.eval.bootstrap, BootstrapConfig, "eval.bootstrap")
    report = layout.reports / "navigation"
    write_navigation_report(drives, report.with_suffix(".md"), report.with_suffix(".csv"), bootstrap)
    products = {t: read_terrain(layout.terrain_dir(t)) for t in cfg.terrains}
    save_navigation_figure(drives, products, layout.figure("navigation"))
    summary = {
        "duration_s": round(time.perf_counter() - started, 2),
        "drives": len(drives),
        "pairs": len(pairs),
        "sources": [s.name for s in specs],
        "success": {s.name: int(sum(d.success for d in drives if d.source == s.name)) for s in specs},
        "drive_wall_time_s": round(float(sum(r["wall_time_s"] for r in results)), 1),
    }
    write_json(layout.report("navigation"), summary)
    return summary
