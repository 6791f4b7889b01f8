"""The dataset stage: every used LiDAR frame of every OK bag -> one training sample.

Inputs, per OK segment of each terrain's ``manifest.json`` (``paths.bags``): the bag;
the base_link poses the labels use (``paths.odometry``, ``odometry.source``, read with
`marstrav.odometry.stored.stored_poses`); the bag's normalised TC map
(``paths.labels/<terrain>/<route_id>/tc_map.npz``, same frame as those poses).

Per frame (every ``lidar_stride``-th scan): the points in base_link at the scan stamp
(`frames.deskew_to_base`), plus the points of the scans of the last
``accumulate.window_m`` metres driven moved there (`accumulate`: in the voxels the scan
leaves empty, one each, the newest), optionally cropped to the BEV grid's box and
capped; each point's colour from the camera frame nearest its own scan
(`colour.point_colours`); the frame's image; the ego BEV label and mask cropped from
the TC map at the frame's pose (`marstrav.labels.bev.bev_label`); the pose. Written
with `shards.ShardWriter` (temp folder, renamed when complete), split by route as the
manifest says.

Scans whose points or stamp the poses do not cover, and scans without a camera frame
within ``max_camera_dt_s``, are skipped, as frames (counted in the summary,
``reports/metrics/dataset.json``) and as past scans of later frames. The summary's
``observed_fraction`` is the share of labelled cells that hold a point of their frame.
A missing manifest, no OK segment, a missing pose or TC-map file, a bag without camera
frames: one-line `InputError`, nothing written.
"""

from __future__ import annotations

import logging
import time
from collections import Counter
from collections.abc import Iterator
from contextlib import closing
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path

import numpy as np
from hydra.utils import instantiate
from joblib import Parallel, delayed
from omegaconf import DictConfig, OmegaConf

from marstrav.bev_grid import BevGrid
from marstrav.config_types import to_typed
from marstrav.configs.data import DatasetConfig  # noqa: F401 - conf/dataset, re-exported
from marstrav.data.accumulate import Odometer, Sweep, SweepHistory, move_points, voxel_merge
from marstrav.data.colour import Camera, TimeNearest, point_colours, stored_image
from marstrav.data.frames import (
    deskew_to_base,
    inside_grid_box,
    motion_since,
    point_stamps_ns,
    pose_at,
    pose_matrix_at,
    pose_xy_yaw,
    poses_cover,
    subsample_indices,
    to_base,
)
from marstrav.data.shards import FrameMeta, ShardWriter
from marstrav.errors import InputError
from marstrav.io.bags import (
    BagError,
    CameraFrame,
    PointCloud,
    PoseSeries,
    Topics,
    bag_topics,
    chain_transform,
    iter_images,
    iter_pointclouds,
    read_camera_info,
    read_tf_static,
)
from marstrav.io.files import write_json
from marstrav.io.manifest import SPLITS, ok_segments
from marstrav.labels.bev import bev_label, observed_cells
from marstrav.labels.bgk import TCMap
from marstrav.layout import Layout
from marstrav.odometry.stored import stored_poses
from marstrav.odometry.trajectory import invert_transforms
from marstrav.selection import selected_terrain_names

log = logging.getLogger(__name__)


# ---- configuration ---------------------------------------------------------------


@dataclass(frozen=True)
class BuildContext:
    """Everything a frame needs besides its bag: config, grid, label crop, poses' frames."""

    config: DatasetConfig
    grid: BevGrid
    topics: Topics
    sampling: str
    fill_value: float
    seed: int
    image_hw: tuple[int, int]


@dataclass(frozen=True)
class Segment:
    """One OK segment of a manifest (`marstrav.io.manifest.Segment`) and where its inputs are."""

    terrain: str
    route_id: str
    base_route_id: str
    split: str
    speed_mps: float
    bag: str  # folder name under paths.bags/<terrain>/
    bag_path: Path
    tc_map_path: Path


# ---- inputs ----------------------------------------------------------------------


def manifest_segments(layout: Layout, terrain: str) -> list[Segment]:
    """The OK segments of the terrain's manifest.json, in manifest order."""
    return [
        Segment(
            terrain,
            entry.route_id,
            entry.base_route_id,
            entry.split,
            float(entry.speed_mps),
            entry.bag,
            layout.bag(terrain, entry.bag),
            layout.tc_map(terrain, entry.route_id),
        )
        for entry in ok_segments(layout.manifest(terrain))
    ]


def segment_poses(cfg: DictConfig, segment: Segment) -> PoseSeries:
    """The base_link poses the labels of this segment were made with (same file, same frame)."""
    return stored_poses(cfg, segment.terrain, segment.route_id)


def count_scans(segment: Segment, topics: Topics) -> int:
    """LiDAR scans in the bag; an InputError when the bag, its LiDAR or camera stream is missing."""
    if not segment.bag_path.is_dir():
        raise InputError(segment.bag_path, f"bag of ok segment {segment.route_id} is missing")
    counts = bag_topics(segment.bag_path)
    for topic in (topics.lidar, topics.camera, topics.camera_info):
        if counts.get(topic, (None, 0))[1] == 0:
            raise InputError(segment.bag_path, f"no messages on {topic} (a frame needs LiDAR, camera and camera_info)")
    return counts[topics.lidar][1]


def check_inputs(cfg: DictConfig, segments: list[Segment], topics: Topics) -> list[int]:
    """Every input exists and parses before anything is written; returns each segment's scan count."""
    scans = []
    for segment in segments:
        scans.append(count_scans(segment, topics))
        segment_poses(cfg, segment)  # parses the TUM file: InputError naming it
        if not segment.tc_map_path.is_file():
            raise InputError(
                segment.tc_map_path, f"missing TC map of ok segment {segment.route_id} (run the labels stage)"
            )
    return scans


def load_tc_map(path: Path) -> TCMap:
    try:
        return TCMap.load_npz(path)
    except (OSError, KeyError, ValueError) as err:
        raise InputError(path, f"cannot read TC map ({err})") from err


# ---- one bag ---------------------------------------------------------------------


class BagRig:
    """The bag's static transforms and camera model, from /tf_static and CameraInfo."""

    def __init__(self, bag: Path, topics: Topics, base_frame: str) -> None:
        self.bag, self.base_frame = bag, base_frame
        self._tf = read_tf_static(bag, topics.tf_static)
        info = read_camera_info(bag, topics.camera_info)
        self.camera = Camera.from_info(info, self.extrinsic(info.frame_id, topics.camera_info), bag)

    def extrinsic(self, child_frame: str, topic: str) -> np.ndarray:
        """T_base_child (4, 4); InputError when the bag has no chain to it."""
        if not child_frame:
            raise InputError(self.bag, f"{topic} messages carry no frame_id: cannot place them on the rover")
        try:
            return chain_transform(self._tf, self.base_frame, child_frame)
        except BagError as err:
            raise InputError(self.bag, err.cause) from None


def scan_points_base(cloud: PointCloud, poses: PoseSeries, T_base_lidar: np.ndarray, deskew: bool) -> np.ndarray:
    """(n, 3) points of the scan in base_link at its stamp, deskewed when asked and possible."""
    if not deskew or cloud.time_offset_s is None:
        return to_base(cloud.xyz, T_base_lidar)
    stamps = point_stamps_ns(cloud.stamp_ns, cloud.time_offset_s, len(cloud.xyz))
    return deskew_to_base(cloud.xyz, stamps, cloud.stamp_ns, poses, T_base_lidar)


def scan_span_ns(cloud: PointCloud, deskew: bool) -> list[int]:
    """The stamps a scan needs poses at: its stamp, and its first and last point when deskewed."""
    span = [int(cloud.stamp_ns)]
    if deskew and cloud.time_offset_s is not None and len(cloud.time_offset_s):
        stamps = point_stamps_ns(cloud.stamp_ns, cloud.time_offset_s, len(cloud.xyz))
        span += [int(stamps.min()), int(stamps.max())]
    return span


def frame_points(
    cloud: PointCloud,
    poses: PoseSeries,
    T_base_lidar: np.ndarray,
    image: CameraFrame,
    camera: Camera,
    ctx: BuildContext,
    frame_id: str,
    counts: BuildCounts,
) -> np.ndarray:
    """(n, 7) float32 x, y, z, r, g, b, colour_valid of one scan (shards.POINT_FIELDS)."""
    xyz = scan_points_base(cloud, poses, T_base_lidar, ctx.config.deskew)
    n_read = len(xyz)
    if ctx.config.crop_to_grid:
        xyz = xyz[inside_grid_box(xyz, ctx.grid)]
    n_inside = len(xyz)
    xyz = xyz[subsample_indices(n_inside, ctx.config.max_points_per_frame, ctx.seed, frame_id)]
    counts.count_points(n_read, n_inside, len(xyz))
    T_b0_bc = motion_since(poses, int(cloud.stamp_ns), [image.stamp_ns])[0]
    colours = point_colours(xyz, image.rgb, camera, T_b0_bc, ctx.config.min_camera_depth_m)
    return np.concatenate([xyz.astype(np.float32), colours], axis=1)


def scan_sweep(
    cloud: PointCloud,
    poses: PoseSeries,
    T_base_lidar: np.ndarray,
    image: CameraFrame,
    camera: Camera,
    ctx: BuildContext,
    odometer_m: float,
) -> Sweep:
    """A whole scan in base_link at its stamp, coloured from its own camera frame (for accumulation)."""
    xyz = scan_points_base(cloud, poses, T_base_lidar, ctx.config.deskew)
    T_b0_bc = motion_since(poses, int(cloud.stamp_ns), [image.stamp_ns])[0]
    colours = point_colours(xyz, image.rgb, camera, T_b0_bc, ctx.config.min_camera_depth_m)
    return Sweep(int(cloud.stamp_ns), odometer_m, pose_matrix_at(poses, int(cloud.stamp_ns)), xyz, colours)


def accumulated_points(
    sweep: Sweep, past: list[Sweep], ctx: BuildContext, frame_id: str, counts: BuildCounts
) -> np.ndarray:
    """(n, 7) float32 points of a scan and its past sweeps (newest first) in base_link at its stamp.

    The scan stays whole; the past fills the voxels it leaves empty, newest first (so the
    pillars' per-pillar cap, first points in input order, also prefers the newest).
    """
    T_base_world = invert_transforms(sweep.T_world_base)
    xyz = np.concatenate([sweep.xyz, *(move_points(s.xyz, T_base_world @ s.T_world_base) for s in past)])
    n_read, n_own = len(xyz), len(sweep.xyz)
    # Indices into the merged cloud, narrowed step by step; the rows are gathered once.
    rows = np.flatnonzero(inside_grid_box(xyz, ctx.grid)) if ctx.config.crop_to_grid else np.arange(n_read)
    n_inside = len(rows)
    if ctx.config.accumulate.voxel_m is not None:
        grid = ctx.grid
        rows = rows[
            voxel_merge(
                xyz[rows],
                int(np.searchsorted(rows, n_own)),
                ctx.config.accumulate.voxel_m,
                (grid.x_min_m, grid.y_min_m, grid.z_min_m),
            )
        ]
    n_voxels = len(rows)
    rows = rows[subsample_indices(n_voxels, ctx.config.max_points_per_frame, ctx.seed, frame_id)]
    counts.count_points(n_read, n_inside, len(rows), n_voxels)
    counts.count_past(len(past), int(np.count_nonzero(rows >= n_own)))
    colours = np.concatenate([sweep.colours, *(s.colours for s in past)])
    return np.concatenate([xyz[rows].astype(np.float32), colours[rows]], axis=1)


def usable_image(
    nearest: CameraFrame | None, cloud: PointCloud, poses: PoseSeries, max_dt_s: float
) -> CameraFrame | None:
    """The nearest camera frame if it is close enough in time and the poses cover its stamp."""
    if nearest is None or abs(nearest.stamp_ns - cloud.stamp_ns) > max_dt_s * 1e9:
        return None
    return nearest if poses_cover(poses, [nearest.stamp_ns]) else None


def check_image(image: CameraFrame, camera: Camera, bag: Path, topic: str) -> None:
    if image.rgb.shape[:2] != (camera.height_px, camera.width_px):
        raise InputError(
            bag,
            f"{topic} image is {image.rgb.shape[1]}x{image.rgb.shape[0]} px but camera_info says "
            f"{camera.width_px}x{camera.height_px}",
        )


def segment_frames(
    segment: Segment, poses: PoseSeries, tc_map: TCMap, ctx: BuildContext, base_frame: str, counts: BuildCounts
) -> Iterator[tuple]:
    """(FrameMeta, points, image, label, mask, pose) of each used scan of one bag, in bag order."""
    topics, bag = ctx.topics, segment.bag_path
    rig = BagRig(bag, topics, base_frame)
    lidar_extrinsics: dict[str, np.ndarray] = {}
    accumulate = ctx.config.accumulate
    history = SweepHistory(accumulate) if accumulate.enabled else None
    odometer = Odometer(poses, accumulate.odometer_bandwidth_s) if accumulate.enabled else None
    with closing(iter_images(bag, topics.camera)) as images, closing(iter_pointclouds(bag, topics.lidar)) as clouds:
        camera_frames = TimeNearest(images)
        if camera_frames.empty:
            raise InputError(bag, f"no camera frames on {topics.camera}")
        for index, cloud in enumerate(clouds):
            counts.scans += 1
            is_frame = index % ctx.config.lidar_stride == 0
            if not is_frame:
                counts.strided_out += 1
            # Strided-out scans still serve as past sweeps; only frames are counted as skipped.
            if not is_frame and history is None:
                continue
            if not poses_cover(poses, scan_span_ns(cloud, ctx.config.deskew)):
                counts.skipped_pose += int(is_frame)
                continue
            odometer_m = odometer.at(int(cloud.stamp_ns)) if odometer is not None else 0.0
            if not is_frame and not history.wants(odometer_m):
                continue
            image = usable_image(camera_frames.nearest(int(cloud.stamp_ns)), cloud, poses, ctx.config.max_camera_dt_s)
            if image is None:
                counts.skipped_camera += int(is_frame)
                continue
            check_image(image, rig.camera, bag, topics.camera)
            if cloud.frame_id not in lidar_extrinsics:
                lidar_extrinsics[cloud.frame_id] = rig.extrinsic(cloud.frame_id, topics.lidar)
            T_base_lidar = lidar_extrinsics[cloud.frame_id]
            frame_id = f"{segment.terrain}/{segment.route_id}/{index:06d}"
            if history is None:
                points = frame_points(cloud, poses, T_base_lidar, image, rig.camera, ctx, frame_id, counts)
            else:
                sweep = scan_sweep(cloud, poses, T_base_lidar, image, rig.camera, ctx, odometer_m)
                if is_frame:
                    points = accumulated_points(sweep, history.window(odometer_m), ctx, frame_id, counts)
                if history.wants(odometer_m):
                    history.push(sweep)
                if not is_frame:
                    continue
            yield (
                frame_meta(segment, frame_id, int(cloud.stamp_ns)),
                points,
                stored_image(image.rgb, ctx.image_hw),
                *frame_label(poses, tc_map, int(cloud.stamp_ns), ctx),
            )


def frame_label(poses: PoseSeries, tc_map: TCMap, stamp_ns: int, ctx: BuildContext) -> tuple[np.ndarray, ...]:
    """(label, mask, pose7): the BEV crop of the TC map at the base pose of stamp_ns."""
    pose7 = pose_at(poses, stamp_ns)
    label, mask = bev_label(tc_map, pose_xy_yaw(pose7), ctx.grid, ctx.sampling, ctx.fill_value)
    return label, mask, pose7


def frame_meta(segment: Segment, frame_id: str, stamp_ns: int) -> FrameMeta:
    return FrameMeta(
        frame_id=frame_id,
        split=segment.split,
        terrain=segment.terrain,
        route_id=segment.route_id,
        base_route_id=segment.base_route_id,
        speed_mps=segment.speed_mps,
        bag=segment.bag,
        stamp_ns=stamp_ns,
    )


# ---- counts and summary ----------------------------------------------------------


@dataclass
class BuildCounts:
    """What the build read, skipped and wrote; `summary()` is the stage's metrics."""

    segments: int = 0
    scans: int = 0
    strided_out: int = 0
    skipped_pose: int = 0
    skipped_camera: int = 0
    points_read: int = 0
    points_outside_grid: int = 0
    points_capped: int = 0
    points_voxel_merged: int = 0
    points_coloured: int = 0
    points_from_past: int = 0
    past_scans: int = 0
    cells_labelled: int = 0
    cells_total: int = 0
    frames_without_label: int = 0
    frames_per_split: Counter = field(default_factory=Counter)
    frames_per_terrain: Counter = field(default_factory=Counter)
    # labelled cells, and those of them holding a point, per split and per X_BANDS band
    labelled_per_split: Counter = field(default_factory=Counter)
    observed_per_split: Counter = field(default_factory=Counter)
    labelled_per_band: Counter = field(default_factory=Counter)
    observed_per_band: Counter = field(default_factory=Counter)
    points_per_frame: list[int] = field(default_factory=list)
    segments_without_frames: list[str] = field(default_factory=list)

    def add(self, other: BuildCounts) -> None:
        """Adds another build's counts (a worker's segment) field by field."""
        for f in fields(self):
            mine, theirs = getattr(self, f.name), getattr(other, f.name)
            if isinstance(mine, Counter):
                mine.update(theirs)
            elif isinstance(mine, list):
                mine.extend(theirs)
            else:
                setattr(self, f.name, mine + theirs)

    def count_points(self, n_read: int, n_inside: int, n_kept: int, n_voxels: int | None = None) -> None:
        """Points merged into a frame, inside the grid box, left by the voxel filter, kept by the cap."""
        n_voxels = n_inside if n_voxels is None else n_voxels
        self.points_read += n_read
        self.points_outside_grid += n_read - n_inside
        self.points_voxel_merged += n_inside - n_voxels
        self.points_capped += n_voxels - n_kept

    def count_past(self, n_scans: int, n_points: int) -> None:
        self.past_scans += n_scans
        self.points_from_past += n_points

    def count_frame(self, meta: FrameMeta, points: np.ndarray, mask: np.ndarray, grid: BevGrid) -> None:
        self.frames_per_split[meta.split] += 1
        self.frames_per_terrain[meta.terrain] += 1
        self.points_per_frame.append(len(points))
        self.points_coloured += int(points[:, 6].sum())
        self.cells_labelled += int(mask.sum())
        self.cells_total += int(mask.size)
        self.frames_without_label += int(not mask.any())
        seen = mask & observed_cells(points[:, :3], grid)
        self.labelled_per_split[meta.split] += int(mask.sum())
        self.observed_per_split[meta.split] += int(seen.sum())
        for band, rows in _x_bands(grid).items():
            self.labelled_per_band[band] += int(mask[rows].sum())
            self.observed_per_band[band] += int(seen[rows].sum())

    def observed_fraction(self) -> dict:
        """Labelled cells holding a point of their frame: over all frames, per split, per x band."""
        total = _fraction(sum(self.observed_per_split.values()), sum(self.labelled_per_split.values()))
        return {
            "total": total,
            **{split: _fraction(self.observed_per_split[split], self.labelled_per_split[split]) for split in SPLITS},
            **{band: _fraction(self.observed_per_band[band], self.labelled_per_band[band]) for band in X_BANDS},
        }

    @property
    def frames(self) -> int:
        return len(self.points_per_frame)

    def summary(self) -> dict:
        points = np.asarray(self.points_per_frame, dtype=np.float64)
        n_points = int(points.sum())
        return {
            "frames": {**{split: self.frames_per_split[split] for split in SPLITS}, "total": self.frames},
            "frames_per_terrain": dict(sorted(self.frames_per_terrain.items())),
            "segments": {"ok": self.segments, "without_frames": len(self.segments_without_frames)},
            "scans": {
                "read": self.scans,
                "strided_out": self.strided_out,
                "skipped_pose_not_covered": self.skipped_pose,
                "skipped_no_camera_frame": self.skipped_camera,
                "used": self.frames,
            },
            "points_per_frame": {
                "mean": round(float(points.mean()), 1) if points.size else 0.0,
                "min": int(points.min()) if points.size else 0,
                "max": int(points.max()) if points.size else 0,
            },
            "points_outside_grid_fraction": _fraction(self.points_outside_grid, self.points_read),
            "points_capped_fraction": _fraction(self.points_capped, self.points_read),
            "points_voxel_merged_fraction": _fraction(self.points_voxel_merged, self.points_read),
            "coloured_point_fraction": _fraction(self.points_coloured, n_points),
            "past_point_fraction": _fraction(self.points_from_past, n_points),
            "past_scans_per_frame": round(self.past_scans / self.frames, 2) if self.frames else 0.0,
            "labelled_cell_fraction": _fraction(self.cells_labelled, self.cells_total),
            "observed_fraction": self.observed_fraction(),
            "frames_without_labelled_cell": self.frames_without_label,
        }


# Bands of labelled cells the observed fraction is also given for, by cell centre x [m]:
# behind the rover (the LiDAR never sees it) and the first 2 m ahead (below its field).
X_BANDS = {"behind_x_lt_0m": (-np.inf, 0.0), "ahead_0_to_2m": (0.0, 2.0)}


def _x_bands(grid: BevGrid) -> dict[str, np.ndarray]:
    centres = grid.centres_x_m()
    return {band: (centres >= lo) & (centres < hi) for band, (lo, hi) in X_BANDS.items()}


def _fraction(part: int, whole: int) -> float:
    return round(part / whole, 6) if whole else 0.0


# ---- the stage -------------------------------------------------------------------


def _topics(cfg: DictConfig) -> Topics:
    return instantiate(cfg.topics)  # conf/topics names its own _target_


def _image_hw(config: DatasetConfig, segments: list[Segment], topics: Topics) -> tuple[int, int]:
    """image_hw, or (null) the first bag's camera size: one image size for the whole dataset."""
    if config.image_hw is not None:
        return config.image_hw
    info = read_camera_info(segments[0].bag_path, topics.camera_info)
    return int(info.height), int(info.width)


def build_context(cfg: DictConfig, segments: list[Segment], topics: Topics) -> BuildContext:
    config = to_typed(cfg.dataset, DatasetConfig, "dataset")
    return BuildContext(
        config=config,
        grid=to_typed(cfg.bev, BevGrid, "bev"),
        topics=topics,
        sampling=str(cfg.labels.crop.sampling),
        fill_value=float(cfg.labels.crop.fill_value),
        seed=int(cfg.seed),
        image_hw=_image_hw(config, segments, topics),
    )


def _metadata(cfg: DictConfig, ctx: BuildContext, terrains: list[str]) -> dict:
    config = {k: v for k, v in asdict(ctx.config).items() if k not in ("out_dir", "metrics_path")}
    if not ctx.config.accumulate.enabled:  # single-scan frames: the index the builder wrote before accumulation
        del config["accumulate"]
    return {
        "builder": "marstrav.data.build",
        "terrains": terrains,
        "dataset": config,
        "image_hw": list(ctx.image_hw),
        "odometry_source": str(cfg.odometry.source),
        "label_crop": {"sampling": ctx.sampling, "fill_value": ctx.fill_value},
        "seed": ctx.seed,
    }


def _normaliser_path(cfg: DictConfig) -> str | None:
    path = Layout.from_paths(cfg.paths).tc_normalizer
    if path.is_file():
        return str(path)
    log.warning("no %s: the dataset index records no normaliser", path)
    return None


def segment_rows(cfg: DictConfig, segment: Segment, ctx: BuildContext) -> tuple[list[tuple], BuildCounts]:
    """The frames of one segment, (meta, points, image, label, mask, pose) in bag order,
    and what reading them counted (a worker's share of the summary)."""
    counts = BuildCounts()
    poses, tc_map = segment_poses(cfg, segment), load_tc_map(segment.tc_map_path)
    rows = list(segment_frames(segment, poses, tc_map, ctx, str(cfg.odometry.base_frame), counts))
    return rows, counts


def write_segment(
    writer: ShardWriter, segment: Segment, rows: list[tuple], ctx: BuildContext, counts: BuildCounts
) -> int:
    """Appends the frames of one segment; returns how many."""
    for meta, points, image, label, mask, pose in rows:
        writer.append(meta, points, image, label, mask, pose)
        counts.count_frame(meta, points, mask, ctx.grid)
    counts.segments += 1
    if not rows:
        counts.segments_without_frames.append(f"{segment.terrain}/{segment.route_id}")
        log.warning(
            "segment %s/%s gave no frame (poses or camera never cover a scan)", segment.terrain, segment.route_id
        )
    return len(rows)


def build_dataset(cfg: DictConfig) -> dict:
    """Builds dataset.out_dir from every OK bag of the selected terrains; returns the summary."""
    from tqdm import tqdm

    terrains, layout = selected_terrain_names(cfg), Layout.from_paths(cfg.paths)
    segments = [s for t in terrains for s in manifest_segments(layout, t)]
    if not segments:
        raise InputError(None, "no terrain selected: the config's terrains is empty")
    topics = _topics(cfg)
    scans = check_inputs(cfg, segments, topics)
    ctx = build_context(cfg, segments, topics)
    counts = BuildCounts()
    # Segments are read in collect.n_jobs processes; their frames come back, and are
    # written, in segment order: the shards are the same bytes with any number of jobs.
    jobs = (delayed(segment_rows)(cfg, segment, ctx) for segment in segments)
    with (
        ShardWriter(
            ctx.config.out_dir,
            OmegaConf.to_container(cfg.bev),
            ctx.image_hw,
            _normaliser_path(cfg),
            ctx.config.frames_per_shard,
            _metadata(cfg, ctx, terrains),
        ) as writer,
        tqdm(total=sum(scans), desc="dataset", unit="scan", disable=None) as bar,
    ):
        results = Parallel(n_jobs=int(cfg.collect.n_jobs), return_as="generator")(jobs)
        for segment, n_scans, (rows, read_counts) in zip(segments, scans, results):
            counts.add(read_counts)
            write_segment(writer, segment, rows, ctx, counts)
            bar.update(n_scans)
        if counts.frames == 0:  # the writer aborts: no empty dataset for training to trip on
            raise InputError(
                cfg.paths.bags,
                f"no frame could be built from {len(segments)} ok segments "
                f"({counts.skipped_pose} scans outside pose coverage, "
                f"{counts.skipped_camera} without a camera frame)",
            )
    return counts.summary()


def run_dataset_stage(cfg: DictConfig) -> dict:
    """build_dataset, then reports/metrics/dataset.json with the stage's duration."""
    started = time.perf_counter()
    summary = build_dataset(cfg)
    duration_s = time.perf_counter() - started
    summary["duration_s"] = round(duration_s, 2)
    summary["frames_per_s"] = round(summary["frames"]["total"] / duration_s, 2) if duration_s > 0 else None
    write_json(cfg.dataset.metrics_path, summary)
    log.info(
        "dataset: %d frames (%s) in %.1f s -> %s",
        summary["frames"]["total"],
        ", ".join(f"{s} {summary['frames'][s]}" for s in SPLITS),
        duration_s,
        cfg.dataset.out_dir,
    )
    return summary
