"""The odometry stage: KISS-ICP over every recorded bag, scored against ground truth.

    data/odometry/<terrain>/kiss_icp/<route_id>.tum       base_link in the bag's odom frame
    data/odometry/<terrain>/kiss_icp/<route_id>/          the same poses as a ROS 2 bag:
                                                          nav_msgs/Odometry on /odometry/kiss_icp
                                                          and odom -> base_link on /tf
    data/odometry/<terrain>/ground_truth/<route_id>.tum   the simulator's pose (map frame)
    reports/odometry.json                                 ATE, relative error, drift per bag
    reports/figures/odometry_<terrain>.png                the longest bag, estimate vs truth

KISS-ICP runs with its own defaults, our range limits and a map voxel chosen on
training routes; the reported drift (all routes) is what the labels inherit.
"""

from __future__ import annotations

import json
import logging
import time
from pathlib import Path

import numpy as np
from omegaconf import DictConfig, OmegaConf

from marstrav.config_types import to_typed
from marstrav.errors import InputError
from marstrav.io.bags import Topics
from marstrav.configs.odometry import OdometryConfig
from marstrav.io.files import atomic_dir, write_json

log = logging.getLogger(__name__)
SOURCES = ("kiss_icp", "ground_truth")
KISS_ICP_TOPIC = "/odometry/kiss_icp"  # nav_msgs/Odometry in the stage's KISS-ICP bags


def ok_segments(bags_dir: Path) -> list[dict]:
    """The manifest's segments that have a bag."""
    manifest_path = bags_dir / "manifest.json"
    if not manifest_path.is_file():
        raise InputError(manifest_path, "missing: run the simulate stage first")
    segments = [s for s in json.loads(manifest_path.read_text())["segments"] if s["status"] == "ok"]
    if not segments:
        raise InputError(manifest_path, "no segment was recorded successfully")
    return segments


def _odometry_one(bag: str, topics: dict, config, out: dict) -> dict:
    """Worker: both trajectories of one bag to TUM, KISS-ICP's also as a bag, and the metrics."""
    from marstrav.odometry import (ground_truth_trajectory, kiss_icp_trajectory,
                                   trajectory_metrics, write_odometry_bag, write_tum)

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

    from marstrav.odometry import plot_trajectory_xy, read_tum

    topics = {k: v for k, v in OmegaConf.to_container(cfg.topics).items() if not k.startswith("_")}
    odometry = to_typed(cfg.odometry, OdometryConfig, "odometry")
    report: dict = {"source_for_labels": cfg.odometry.source, "terrains": {}}
    started = time.perf_counter()
    segments_of = {terrain: ok_segments(Path(cfg.paths.bags) / terrain) for terrain in cfg.terrains}
    longest_of = {}
    with atomic_dir(cfg.paths.odometry) as staging:
        for terrain, segments in segments_of.items():
            bags_dir = Path(cfg.paths.bags) / terrain
            jobs = []
            for seg in segments:
                out = {src: str(staging / terrain / src / f"{seg['route_id']}.tum") for src in SOURCES}
                out["kiss_icp_bag"] = str(staging / terrain / "kiss_icp" / seg["route_id"])
                jobs.append(delayed(_odometry_one)(str(bags_dir / seg["bag"]), topics, odometry, out))
            results = list(tqdm(Parallel(n_jobs=int(cfg.collect.n_jobs), return_as="generator")(jobs),
                                total=len(jobs), desc=f"odometry {terrain}", unit="bag"))
            per_bag = {seg["route_id"]: res for seg, res in zip(segments, results)}
            report["terrains"][terrain] = {"bags": per_bag, "summary": _summary(per_bag)}
            longest_of[terrain] = max(segments, key=lambda s: s["length_m"])["route_id"]
    for terrain, longest in longest_of.items():
        out_dir = Path(cfg.paths.odometry) / terrain
        plot_trajectory_xy(Path(cfg.paths.figures) / f"odometry_{terrain}.png",
                           read_tum(out_dir / "kiss_icp" / f"{longest}.tum", "odom", "base_link"),
                           read_tum(out_dir / "ground_truth" / f"{longest}.tum", "map", "base_link"),
                           f"{terrain} {longest}: KISS-ICP vs ground truth")
    write_json(Path(cfg.paths.reports) / "odometry.json", report)
    write_json(Path(cfg.paths.reports) / "metrics" / "odometry.json",
               {"duration_s": round(time.perf_counter() - started, 2),
                **{t: v["summary"] for t, v in report["terrains"].items()}})
    return report


def _summary(per_bag: dict) -> dict:
    """Mean and worst over bags (None-valued metrics of stationary bags left out)."""
    out = {"bags": len(per_bag)}
    for key in ("ate_rmse_m", "rpe_translation_pct", "final_drift_pct", "ms_per_frame"):
        values = np.array([m[key] for m in per_bag.values() if m.get(key) is not None], dtype=float)
        if values.size:
            out[f"{key}_mean"] = round(float(values.mean()), 4)
            out[f"{key}_max"] = round(float(values.max()), 4)
    return out
