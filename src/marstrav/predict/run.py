"""The trained network over the LiDAR frames of one bag -> a costmap bag and a PNG strip.

Per frame (every ``every``-th scan, at most ``max_frames``): the dataset's network input
(`frames.input_frames`), the network's costmap (`network.predict_costmap`), then into
the bag, all stamped at the scan's header stamp:

    /costmap     nav_msgs/OccupancyGrid in the base frame (`costmap_bag` for the layout)
    /tf          odom -> base frame (the poses used, interpolated at the stamp)
    <lidar>      the input scan, its bytes as recorded (predicted scans only)
    /tf_static   every message of the input bag's static transforms, as recorded

The bag is written by `CostmapBagWriter` under a scratch folder (renamed there when
complete); the command then moves its files into OUT all or none.
"""

from __future__ import annotations

import math
import sys
from contextlib import closing
from dataclasses import dataclass, field
from itertools import islice
from pathlib import Path

import numpy as np

from marstrav.errors import InputError
from marstrav.io.bags import TF_STATIC_TOPIC, PoseSeries, Topics, bag_topics
from marstrav.predict.costmap_bag import UNKNOWN_COST, CostmapBagWriter, occupancy_data, raw_messages
from marstrav.predict.figure import strip_positions
from marstrav.predict.frames import frame_context, input_frames
from marstrav.predict.network import predict_costmap

BAG_NAME = "costmaps"  # OUT/costmaps.mcap beside OUT/metadata.yaml: OUT is itself a rosbag2 folder


@dataclass(frozen=True)
class PredictOptions:
    every: int = 1  # every N-th LiDAR scan is predicted
    max_frames: int | None = None
    only_observed: bool = False  # cells without an input point are unknown (-1)
    costmap_topic: str = "/costmap"
    strip_frames: int = 4  # rows of OUT/costmaps.png

    def __post_init__(self) -> None:
        if self.every < 1:
            raise InputError("--every", f"must be >= 1, got {self.every}")
        if self.max_frames is not None and self.max_frames < 1:
            raise InputError("--max-frames", f"must be >= 1, got {self.max_frames}")


@dataclass
class Prediction:
    """What predict_bag wrote and saw."""

    bag_dir: Path  # the finished costmap bag folder (BAG_NAME.mcap, metadata.yaml)
    stamps_ns: list[int]  # of the predicted frames, in bag order
    strip: list[tuple] = field(default_factory=list)  # rows for figure.save_costmap_strip
    counts: object = None  # data.build.BuildCounts of the frame loop
    n_scans: int = 0
    mean_cost: float = float("nan")  # over known cells of all frames, 0..100
    cost_cells: int = 0  # known cells of all frames


def expected_frames(n_scans: int, options: PredictOptions) -> int:
    n = math.ceil(n_scans / options.every)
    return n if options.max_frames is None else min(n, options.max_frames)


def check_bag_topics(bag: Path, topics: Topics, needs: dict[str, str]) -> int:
    """Every topic a prediction reads has messages; returns the LiDAR scan count.

    needs: {topic key: the option that renames it}. A missing bag or topic is one line.
    """
    have = bag_topics(bag)
    for key, option in needs.items():
        topic = getattr(topics, key)
        if have.get(topic, (None, 0))[1] == 0:
            listed = ", ".join(have) or "none"
            raise InputError(bag, f"no messages on {topic} ({key}: set {option}); topics: {listed}")
    return have[topics.lidar][1]


def _strip_row(frame, data: np.ndarray, grid, first_ns: int) -> tuple:
    cost = data.reshape(grid.num_cells_y, grid.num_cells_x).T.astype(np.float32)  # back to [i, j]
    cost[cost == UNKNOWN_COST] = np.nan
    return f"scan {frame.scan_index} (+{(frame.stamp_ns - first_ns) * 1e-9:.1f} s)", frame.image, frame.points, cost


def predict_bag(
    bag: Path, network, poses: PoseSeries, cfg, topics: Topics, options: PredictOptions, scratch: Path, n_scans: int
) -> Prediction:
    """Writes scratch/BAG_NAME (a rosbag2 folder) and returns what it holds."""
    from tqdm import tqdm

    from marstrav.data.build import BuildCounts
    from marstrav.labels.bev import observed_cells

    ctx = frame_context(cfg, bag, topics, options.every)
    grid = network.grid
    if grid != ctx.grid:
        raise InputError("conf/bev", f"the network's grid {grid} is not the config's BEV grid {ctx.grid}")
    base, odom = poses.child_frame_id.lstrip("/"), poses.frame_id.lstrip("/")
    counts, expected = BuildCounts(), expected_frames(n_scans, options)
    shown, prediction = strip_positions(expected, options.strip_frames), Prediction(scratch / BAG_NAME, [])
    cost_sum, cost_cells, last, first_ns = 0.0, 0, None, 0
    with (
        CostmapBagWriter(prediction.bag_dir) as writer,
        tqdm(total=expected, desc="marstrav predict", unit="frame", disable=None, file=sys.stderr) as bar,
    ):
        predicted = {}  # scan index -> stamp
        with closing(input_frames(bag, poses, ctx, counts)) as frames:
            for ordinal, frame in enumerate(islice(frames, options.max_frames)):
                costmap = predict_costmap(network, frame.points, frame.image)
                unknown = ~observed_cells(frame.points[:, :3], grid) if options.only_observed else None
                data = occupancy_data(costmap, unknown)
                writer.write_costmap(options.costmap_topic, frame.stamp_ns, base, grid, data)
                writer.write_tf(frame.stamp_ns, odom, base, frame.pose[:3], frame.pose[3:7])
                predicted[frame.scan_index] = frame.stamp_ns
                known = data[data != UNKNOWN_COST]
                cost_sum, cost_cells = cost_sum + float(known.sum()), cost_cells + len(known)
                first_ns = frame.stamp_ns if ordinal == 0 else first_ns
                if ordinal in shown:
                    prediction.strip.append(_strip_row(frame, data, grid, first_ns))
                last = (frame, data)
                bar.update()
        if not predicted:
            raise InputError(
                bag,
                f"too few frames: none of {counts.scans} LiDAR scans on {topics.lidar} could be "
                f"predicted ({counts.skipped_pose} outside the poses' time span, "
                f"{counts.skipped_camera} without a camera frame within "
                f"{ctx.config.max_camera_dt_s} s)",
            )
        if len(prediction.strip) < min(options.strip_frames, len(predicted)) and ordinal not in shown:
            prediction.strip.append(_strip_row(*last, grid, first_ns))  # frames were skipped: show the last one too
        _copy_scans(bag, topics.lidar, predicted, writer)
        with closing(raw_messages(bag, topics.tf_static)) as messages:
            for _, log_ns, msgtype, raw in messages:
                writer.write_raw(TF_STATIC_TOPIC, msgtype, log_ns, raw)
    prediction.stamps_ns = sorted(predicted.values())
    prediction.counts, prediction.n_scans = counts, n_scans
    prediction.cost_cells = cost_cells
    prediction.mean_cost = cost_sum / cost_cells if cost_cells else float("nan")
    return prediction


def _copy_scans(bag: Path, topic: str, predicted: dict[int, int], writer: CostmapBagWriter) -> None:
    """The predicted scans as recorded, logged at their header stamps (the costmaps' stamps)."""
    last_index = max(predicted)
    with closing(raw_messages(bag, topic)) as messages:
        for index, _, msgtype, raw in messages:
            if index in predicted:
                writer.write_raw(topic, msgtype, predicted[index], raw)
            if index >= last_index:
                break
