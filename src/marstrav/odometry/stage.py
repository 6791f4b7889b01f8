"""The odometry stage: KISS-ICP over every recorded bag, scored against ground truth.

    data/odometry/<terrain>/kiss_icp/<route_id>.tum       base_link in the bag's odom frame
    data/odometry/<terrain>/kiss_icp/<route_id>/          the same poses as a ROS 2 bag:
                                                          nav_msgs/Odometry on /odometry/kiss_icp
                                                          and odom -> base_link on /tf
    data/odometry/<terrain>/ground_truth/<route_id>.tum   the simulator's pose (map frame)
    reports/odometry.json                                 ATE, relative error, drift per bag
    reports/figures/odometry.png                          per terrain, the longest bag and the
                                                          worst (largest ATE), estimate vs truth

KISS-ICP runs with its own defaults, our range limits and a map voxel chosen on
training routes; the reported drift (all routes) is what the labels inherit.
"""

from __future__ import annotations

import dataclasses
import logging
import time
from pathlib import Path

import numpy as np
from omegaconf import DictConfig, OmegaConf

from marstrav.config_types import to_typed
from marstrav.configs.odometry import OdometryConfig
from marstrav.io.bags import Topics
from marstrav.io.files import atomic_dir, write_json
from marstrav.io.manifest import ok_segments
from marstrav.layout import Layout
from marstrav.odometry.config import SOURCES

log = logging.getLogger(__name__)
KISS_ICP_TOPIC = "/odometry/kiss_icp"  # nav_msgs/Odometry in the stage's KISS-ICP bags


def _odometry_one(bag: str, topics: dict, config, out: dict) -> dict:
    """Worker: both trajectories of one bag to TUM, KISS-ICP's also as a bag, and the metrics."""
    from marstrav.odometry import (
        ground_truth_trajectory,
        kiss_icp_trajectory,
        trajectory_metrics,
        write_odometry_bag,
        write_tum,
    )

    names = Topics(**topics)
    started = time.perf_counter()
    estimated = kiss_icp_trajectory(Path(bag), names, config)
    elapsed = time.perf_counter() - started
    truth = ground_truth_trajectory(Path(bag), names, config)
    write_tum(out["kiss_icp"], estimated)
    write_odometry_bag(out["kiss_icp_bag"], estimated, KISS_ICP_TOPIC, names.tf)
    write_tum(out["ground_truth"], truth)
    metrics = trajectory_metrics(estimated, truth, config.metrics).to_dict()
    metrics["ms_per_frame"] = round(1e3 * elapsed / max(len(estimated.stamp_ns), 1), 2)
    return metrics


def run_odometry_stage(cfg: DictConfig) -> dict:
    """Odometry of every OK bag of every terrain; writes reports/odometry.json.

    The trajectories of all terrains are written to a temporary folder that replaces
    <paths.odometry> only when every bag is done: a failure leaves the previous outputs.
    """
    from joblib import Parallel, delayed
    from tqdm import tqdm

    topics = {k: v for k, v in OmegaConf.to_container(cfg.topics).items() if not k.startswith("_")}
    odometry = to_typed(cfg.odometry, OdometryConfig, "odometry")
    report: dict = {"source_for_labels": cfg.odometry.source, "terrains": {}}
    started = time.perf_counter()
    layout = Layout.from_paths(cfg.paths)
    segments_of = {terrain: ok_segments(layout.manifest(terrain)) for terrain in cfg.terrains}
    shown_of = {}
    with atomic_dir(layout.odometry) as staging:
        staged = dataclasses.replace(layout, odometry=Path(staging))
        for terrain, segments in segments_of.items():
            jobs = []
            for seg in segments:
                out = {src: str(staged.odometry_poses(terrain, src, seg.route_id)) for src in SOURCES}
                out["kiss_icp_bag"] = str(staged.kiss_icp_bag(terrain, seg.route_id))
                jobs.append(delayed(_odometry_one)(str(layout.bag(terrain, seg.bag)), topics, odometry, out))
            results = list(
                tqdm(
                    Parallel(n_jobs=int(cfg.collect.n_jobs), return_as="generator")(jobs),
                    total=len(jobs),
                    desc=f"odometry {terrain}",
                    unit="bag",
                )
            )
            per_bag = {seg.route_id: res for seg, res in zip(segments, results)}
            report["terrains"][terrain] = {"bags": per_bag, "summary": _summary(per_bag)}
            shown_of[terrain] = _bags_to_show(segments, per_bag)
    _odometry_figure(layout, shown_of)
    write_json(layout.report("odometry"), report)
    write_json(
        layout.metrics("odometry"),
        {
            "duration_s": round(time.perf_counter() - started, 2),
            **{t: v["summary"] for t, v in report["terrains"].items()},
        },
    )
    return report


def _bags_to_show(segments, per_bag: dict) -> list[tuple[str, str]]:
    """(what, route id) of the longest bag and of the one with the largest ATE."""
    longest = max(segments, key=lambda s: s.length_m).route_id
    with_ate = [r for r, m in per_bag.items() if m.get("ate_rmse_m") is not None]
    shown = [("longest", longest)]
    if with_ate:
        worst = max(with_ate, key=lambda r: per_bag[r]["ate_rmse_m"])
        shown.append((f"worst, ATE {per_bag[worst]['ate_rmse_m']:.2f} m", worst))
    return shown


def _odometry_figure(layout: Layout, shown_of: dict) -> None:
    from marstrav.odometry import plot_trajectory_panels, read_tum

    rows = [
        [
            (
                f"{terrain}: {route} ({what})",
                read_tum(layout.odometry_poses(terrain, "kiss_icp", route), "odom", "base_link"),
                read_tum(layout.odometry_poses(terrain, "ground_truth", route), "map", "base_link"),
            )
            for what, route in shown
        ]
        for terrain, shown in shown_of.items()
    ]
    if rows:
        plot_trajectory_panels(layout.figure("odometry"), rows, "KISS-ICP (estimate) against ground truth, top view")


def _summary(per_bag: dict) -> dict:
    """Mean and worst over bags (None-valued metrics of stationary bags left out)."""
    out = {"bags": len(per_bag)}
    for key in ("ate_rmse_m", "rpe_translation_pct", "final_drift_pct", "ms_per_frame"):
        values = np.array([m[key] for m in per_bag.values() if m.get(key) is not None], dtype=float)
        if values.size:
            out[f"{key}_mean"] = round(float(values.mean()), 4)
            out[f"{key}_max"] = round(float(values.max()), 4)
    return out
