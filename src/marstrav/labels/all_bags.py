"""The labels of every OK bag of the configured terrains, and the normaliser fitted on them.

The labels stage writes these (`marstrav.labels.stage`); the label_quality stage makes
them afresh with other poses or smoothing, in memory (`marstrav.labels.quality_stage`).
"""

from __future__ import annotations

import numpy as np
from hydra.utils import instantiate
from omegaconf import DictConfig

from marstrav.config_types import to_typed
from marstrav.configs.labels import LabelsConfig
from marstrav.io.bags import Topics
from marstrav.io.manifest import Segment, ok_segments
from marstrav.labels.from_bag import label_bag
from marstrav.labels.normalize import TCNormalizer
from marstrav.layout import Layout
from marstrav.odometry.stored import stored_poses


def bag_topics_of(cfg: DictConfig) -> Topics:
    """The topic names of conf/topics."""
    return instantiate(cfg.topics)  # conf/topics names its own _target_


def label_all_bags(
    cfg: DictConfig, source: str | None = None, bandwidth_s: float | None = None
) -> dict[tuple[str, str], tuple[Segment, object]]:
    """(terrain, route_id) -> (segment, BagLabels) for every OK bag, with the poses of
    `source` (default odometry.source) smoothed at `bandwidth_s` (default
    labels.pose_smoothing.bandwidth_s)."""
    from joblib import Parallel, delayed
    from tqdm import tqdm

    if bandwidth_s is None:
        bandwidth_s = float(cfg.labels.pose_smoothing.bandwidth_s)
    topics, out, layout = bag_topics_of(cfg), {}, Layout.from_paths(cfg.paths)
    tc_config = to_typed(cfg.labels, LabelsConfig, "labels")
    for terrain in cfg.terrains:
        segments = ok_segments(layout.manifest(terrain))
        # collect.n_jobs bags at once, as the odometry stage; results come back in order
        jobs = (
            delayed(label_bag)(
                layout.bag(terrain, seg.bag),
                topics,
                tc_config,
                stored_poses(cfg, terrain, seg.route_id, source),
                bandwidth_s,
            )
            for seg in segments
        )
        labelled = Parallel(n_jobs=int(cfg.collect.n_jobs), return_as="generator")(jobs)
        for seg, labels in zip(segments, tqdm(labelled, total=len(segments), desc=f"labels {terrain}", unit="bag")):
            out[(terrain, seg.route_id)] = (seg, labels)
    return out


def fit_normalizer(labelled: dict, percentiles) -> TCNormalizer:
    """Min-max between percentiles of the training routes' cells only."""
    train = [labels.cells.tc_raw for seg, labels in labelled.values() if seg.split == "train"]
    return TCNormalizer.fit(np.concatenate(train), tuple(percentiles))
