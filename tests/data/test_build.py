"""marstrav.data.build, frames, colour: the dataset stage on hand-built cases and bags.

The end-to-end bags are written here with BagWriter: a rover drives an arc at 2 m/s
over flat ground painted with a smooth colour field, a LiDAR casts rays at the ground
in 10 time slices per scan (from the pose of each slice's time), and a camera renders
the painted ground from the pose of its own time. So every stored point has a known
true position (the ray hit) and a known true colour (the paint there), and a frame's
deskew, extrinsics and scan-to-image motion compensation are all checked by numbers.
"""

from __future__ import annotations

import hashlib
import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial import cKDTree
from scipy.spatial.transform import Rotation

from marstrav.bev_grid import BevGrid
from marstrav.config import REPO_ROOT, compose
from marstrav.config_types import to_typed
from marstrav.data.build import DatasetConfig, build_dataset, run_dataset_stage
from marstrav.data.colour import Camera, TimeNearest, point_colours, stored_image
from marstrav.data.frames import (
    deskew_to_base,
    inside_grid_box,
    pose_xy_yaw,
    subsample_indices,
    yaw_from_quaternion,
)
from marstrav.data.shards import ShardedDataset
from marstrav.errors import InputError
from marstrav.io.bags import BagWriter, CameraFrame, PoseSeries, Topics
from marstrav.labels.bev import bev_label
from marstrav.labels.bgk import TCMap, interpolate_tc_grid
from marstrav.odometry import write_tum
from marstrav.testing.config import typed_config

S = 1_000_000_000
EPOCH_NS = 1_700_000_000 * S
TOPICS = Topics()
# camera_link -> camera_optical (REP 103): optical z = link x, x = -link y, y = -link z.
R_LINK_OPTICAL = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])


def _rigid(xyz, R=np.eye(3)) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, xyz
    return T


def _pitch_down(deg: float) -> np.ndarray:
    return Rotation.from_euler("y", deg, degrees=True).as_matrix()  # +pitch tilts x towards -z


# ---- colour projection: a hand-built camera ------------------------------------------------

# A 5 x 3 px camera at the base origin looking along base x: fx = fy = 100 px, principal
# point on pixel (row 1, col 2), the centre pixel. Every pixel has its own colour.
HAND_K = np.array([[100.0, 0.0, 2.0], [0.0, 100.0, 1.0], [0.0, 0.0, 1.0]])
HAND_RGB = np.arange(15 * 3, dtype=np.uint8).reshape(3, 5, 3) * 5 + 10
HAND_CAMERA = Camera(HAND_K, np.zeros(5), "plumb_bob", 5, 3, _rigid([0.0, 0.0, 0.0], R_LINK_OPTICAL))


def _colours(points, T_b0_bc=np.eye(4)):
    return point_colours(np.asarray(points, float), HAND_RGB, HAND_CAMERA, T_b0_bc, min_depth_m=0.1)


def test_a_point_on_the_optical_axis_gets_the_centre_pixel():
    colours = _colours([[10.0, 0.0, 0.0]])
    np.testing.assert_allclose(colours[0, :3], HAND_RGB[1, 2] / 255.0, rtol=1e-6)
    assert colours[0, 3] == 1.0


def test_a_point_behind_the_camera_is_not_coloured():
    colours = _colours([[-10.0, 0.0, 0.0], [0.05, 0.0, 0.0]])  # behind; in front but nearer than min depth
    np.testing.assert_array_equal(colours, 0.0)


def test_off_axis_points_land_on_the_pixels_k_gives():
    # base +y (left) is optical -x: u = cx + fx * (-0.1) / 10 = 2 - 1 = 1 -> column 1.
    # base +z (up) is optical -y:   v = cy + fy * (-0.1) / 10 = 1 - 1 = 0 -> row 0.
    # base y = +0.25: u = 2 - 2.5 = -0.5, the left edge of column 0 (inside);
    # base y = +0.26: u = -0.6, off the image; base y = -0.3: u = 5.0 > W - 0.5, off.
    colours = _colours([[10.0, 0.1, 0.0], [10.0, 0.0, 0.1], [10.0, 0.25, 0.0], [10.0, 0.26, 0.0], [10.0, -0.3, 0.0]])
    np.testing.assert_allclose(colours[0, :3], HAND_RGB[1, 1] / 255.0, rtol=1e-6)
    np.testing.assert_allclose(colours[1, :3], HAND_RGB[0, 2] / 255.0, rtol=1e-6)
    np.testing.assert_allclose(colours[2, :3], HAND_RGB[1, 0] / 255.0, rtol=1e-6)
    np.testing.assert_array_equal(colours[:, 3], [1, 1, 1, 0, 0])
    np.testing.assert_array_equal(colours[3:, :3], 0.0)


def test_colours_follow_the_rover_between_scan_and_image():
    # The image was taken after the rover drove 5 m forward: the point 10 m ahead at scan
    # time is 5 m ahead of the camera, so its 0.1 m to the left is u = 2 - 100 * 0.1 / 5 = 0.
    colours = _colours([[10.0, 0.1, 0.0]], T_b0_bc=_rigid([5.0, 0.0, 0.0]))
    np.testing.assert_allclose(colours[0, :3], HAND_RGB[1, 0] / 255.0, rtol=1e-6)


def test_polynomial_distortion_moves_the_pixel_outwards():
    # fx = fy = 10 px: the 5 px image spans x/z in [-0.25, 0.25]. The point 0.15 m left at
    # 1 m has x/z = -0.15: pinhole u = 2 - 1.5 = 0.5 -> column 1. With k1 = 2 (plumb_bob),
    # x_d = x (1 + k1 r^2) = -0.15 * 1.045 = -0.15675: u = 0.4325 -> column 0.
    K = np.array([[10.0, 0.0, 2.0], [0.0, 10.0, 1.0], [0.0, 0.0, 1.0]])
    point = np.array([[1.0, 0.15, 0.0]])
    for D, column in ((np.zeros(5), 1), (np.array([2.0, 0.0, 0.0, 0.0, 0.0]), 0)):
        camera = Camera(K, D, "plumb_bob", 5, 3, HAND_CAMERA.T_base_optical)
        colours = point_colours(point, HAND_RGB, camera, np.eye(4), min_depth_m=0.1)
        np.testing.assert_allclose(colours[0, :3], HAND_RGB[1, column] / 255.0, rtol=1e-6)


def test_unsupported_distortion_model_is_an_input_error():
    from marstrav.io.bags import CameraInfo

    info = CameraInfo(0, "cam", 5, 3, HAND_K, np.array([0.1, 0, 0, 0]), "equidistant", np.zeros((3, 4)))
    with pytest.raises(InputError, match="equidistant"):
        Camera.from_info(info, np.eye(4), "bag")


def test_time_nearest_picks_the_closer_frame_and_the_earlier_on_a_tie():
    frames = [CameraFrame(stamp, "cam", np.zeros((1, 1, 3), np.uint8)) for stamp in (0, 200, 400)]
    nearest = TimeNearest(iter(frames))
    picked = [nearest.nearest(t).stamp_ns for t in (-50, 90, 100, 110, 390, 900)]
    assert picked == [0, 0, 0, 200, 400, 400]
    assert TimeNearest(iter([])).empty


def test_stored_image_is_resized_with_area_averaging():
    rgb = np.zeros((4, 4, 3), np.uint8)
    rgb[:2, :2] = 200  # top-left 2 x 2 block
    small = stored_image(rgb, (2, 2))
    assert small.shape == (2, 2, 3) and small.dtype == np.uint8
    np.testing.assert_array_equal(small[..., 0], [[200, 0], [0, 0]])
    np.testing.assert_array_equal(stored_image(rgb, (4, 4)), rgb)


# ---- deskew and the other frame pieces -------------------------------------------------------


def _straight_poses(speed_mps: float, t_end_s: float = 1.0, rate_hz: float = 50.0) -> PoseSeries:
    t = np.arange(0.0, t_end_s + 1e-9, 1.0 / rate_hz)
    stamps = EPOCH_NS + np.round(t * S).astype(np.int64)
    position = np.column_stack([speed_mps * t, np.zeros_like(t), np.full_like(t, 0.3)])
    return PoseSeries(stamps, position, np.tile([0.0, 0.0, 0.0, 1.0], (len(t), 1)), "odom", "base_link")


def test_deskew_moves_a_late_point_by_the_distance_driven_since_the_stamp():
    # The rover drives +x at v = 2 m/s; the LiDAR sits 0.25 m ahead of and 0.45 m above
    # base_link. A point cast at t0 + 0.05 s, 5 m ahead of the LiDAR, is 5.25 m ahead of
    # the base *at its own time*; the base at t0 is v * 0.05 = 0.1 m behind that base, so
    # seen from it the point is farther ahead: x = 5 + 0.25 + 0.1 = 5.35 m (not 5.15).
    v, t0 = 2.0, EPOCH_NS + 200_000_000
    T_base_lidar = _rigid([0.25, 0.0, 0.45])
    xyz = np.array([[5.0, 0.0, 0.0], [5.0, 0.0, 0.0], [5.0, 1.0, -0.45]])
    stamps = np.array([t0, t0 + 50_000_000, t0 + 50_000_000])
    base = deskew_to_base(xyz, stamps, t0, _straight_poses(v), T_base_lidar)
    np.testing.assert_allclose(base, [[5.25, 0.0, 0.45], [5.35, 0.0, 0.45], [5.35, 1.0, 0.0]], atol=1e-9)


def test_deskew_applies_the_lidar_rotation():
    # LiDAR pitched 15 deg down: its x axis points 15 deg below the horizon in base_link.
    T_base_lidar = _rigid([0.25, 0.0, 0.45], _pitch_down(15.0))
    t0 = EPOCH_NS + 100_000_000
    base = deskew_to_base(np.array([[5.0, 0.0, 0.0]]), np.array([t0]), t0, _straight_poses(1.0), T_base_lidar)
    c, s = np.cos(np.radians(15.0)), np.sin(np.radians(15.0))
    np.testing.assert_allclose(base[0], [0.25 + 5 * c, 0.0, 0.45 - 5 * s], atol=1e-9)


def test_inside_grid_box_is_half_open_on_every_axis():
    grid = BevGrid(x_min_m=-2.0, x_max_m=18.0, y_min_m=-10.0, y_max_m=10.0, z_min_m=-3.0, z_max_m=3.0, cell_size_m=0.2)
    points = np.array(
        [[-2.0, 0, 0], [18.0, 0, 0], [0, -10.0, 0], [0, 10.0, 0], [0, 0, -3.0], [0, 0, 3.0], [17.99, 9.99, 2.99]]
    )
    np.testing.assert_array_equal(inside_grid_box(points, grid), [1, 0, 1, 0, 1, 0, 1])


def test_subsample_is_capped_sorted_and_deterministic_per_frame():
    a = subsample_indices(1000, 100, seed=0, frame_id="t/r/000001")
    assert len(a) == 100 and np.all(np.diff(a) > 0)
    np.testing.assert_array_equal(a, subsample_indices(1000, 100, seed=0, frame_id="t/r/000001"))
    assert not np.array_equal(a, subsample_indices(1000, 100, seed=0, frame_id="t/r/000002"))
    np.testing.assert_array_equal(subsample_indices(50, 100, 0, "x"), np.arange(50))
    np.testing.assert_array_equal(subsample_indices(50, None, 0, "x"), np.arange(50))


def test_yaw_from_quaternion_ignores_roll_and_pitch():
    q = Rotation.from_euler("ZYX", [30.0, 10.0, -5.0], degrees=True).as_quat()
    assert yaw_from_quaternion(q) == pytest.approx(np.radians(30.0), abs=1e-12)
    np.testing.assert_allclose(pose_xy_yaw(np.array([1.0, 2.0, 3.0, *q])), [1.0, 2.0, np.radians(30.0)])


def test_dataset_config_refuses_typos_and_bad_values():
    with pytest.raises(InputError, match=r"^dataset\.lidar_strid: Key 'lidar_strid' not in 'DatasetConfig'$"):
        to_typed({"out_dir": "d", "metrics_path": "m", "lidar_strid": 2}, DatasetConfig, "dataset")
    with pytest.raises(InputError, match=r"^dataset\.lidar_stride: must be >= 1, got 0$"):
        typed_config("dataset", lidar_stride=0)


# ---- painted-ground bags ---------------------------------------------------------------------

SPEED_MPS, YAW_RATE_RADPS, BASE_HEIGHT_M = 2.0, 0.2, 0.3
LIDAR_HZ, SLICES, RAYS_PER_SLICE, MAX_RANGE_M = 10.0, 10, 300, 25.0
CAMERA_HZ, IMAGE_HW = 5.0, (240, 320)
T_BASE_LIDAR = _rigid([0.25, 0.0, 0.45], _pitch_down(15.0))
# A camera on a 1.5 m mast looking 35 deg down: the ground fills the image at a steep
# enough angle that one pixel covers a few centimetres of it.
T_BASE_CAMERA_LINK = _rigid([0.3, 0.0, 1.5], _pitch_down(35.0))
T_BASE_OPTICAL = T_BASE_CAMERA_LINK @ _rigid([0.0, 0.0, 0.0], R_LINK_OPTICAL)
CAMERA_K = np.array([[160.0, 0.0, 159.5], [0.0, 160.0, 119.5], [0.0, 0.0, 1.0]])  # 90 x 74 deg


def paint_rgb(x_m, y_m) -> np.ndarray:
    """The ground's colour in [0, 1]: smooth (8 m and 6 m wavelengths), distinct in r and g."""
    x_m, y_m = np.asarray(x_m, float), np.asarray(y_m, float)
    return np.stack(
        [0.5 + 0.4 * np.sin(2 * np.pi * x_m / 8.0), 0.5 + 0.4 * np.sin(2 * np.pi * y_m / 6.0), np.full_like(x_m, 0.3)],
        axis=-1,
    )


def base_pose(t_s: float, start_xy=(0.0, 0.0)) -> np.ndarray:
    """T_world_base at t: an arc of radius v / omega, level, starting along +x."""
    yaw = YAW_RATE_RADPS * t_s
    radius = SPEED_MPS / YAW_RATE_RADPS
    xyz = [start_xy[0] + radius * np.sin(yaw), start_xy[1] + radius * (1 - np.cos(yaw)), BASE_HEIGHT_M]
    return _rigid(xyz, Rotation.from_euler("z", yaw).as_matrix())


def _ground_hits(T_world_sensor: np.ndarray, directions: np.ndarray, max_range_m: float):
    """Ranges to z = 0 along sensor-frame unit directions, and which rays hit within range."""
    d_world = directions @ T_world_sensor[:3, :3].T
    z0 = T_world_sensor[2, 3]
    with np.errstate(divide="ignore", invalid="ignore"):
        ranges = np.where(d_world[:, 2] < 0, -z0 / d_world[:, 2], np.inf)
    return ranges, ranges < max_range_m


def lidar_scan(t0_s: float, rng, start_xy):
    """(xyz_lidar, time_offset_s, world_hits) of one scan, each slice cast from its own pose."""
    xyz, offsets, world = [], [], []
    for j in range(SLICES):
        t_s = t0_s + j / (LIDAR_HZ * SLICES)
        azimuth = rng.uniform(0, 2 * np.pi, RAYS_PER_SLICE)
        elevation = np.radians(rng.uniform(-52.0, 7.0, RAYS_PER_SLICE))
        directions = np.column_stack(
            [np.cos(elevation) * np.cos(azimuth), np.cos(elevation) * np.sin(azimuth), np.sin(elevation)]
        )
        T_world_lidar = base_pose(t_s, start_xy) @ T_BASE_LIDAR
        ranges, hit = _ground_hits(T_world_lidar, directions, MAX_RANGE_M)
        local = directions[hit] * ranges[hit, None]
        xyz.append(local)
        offsets.append(np.full(int(hit.sum()), t_s - t0_s))
        world.append(local @ T_world_lidar[:3, :3].T + T_world_lidar[:3, 3])
    return np.concatenate(xyz), np.concatenate(offsets), np.concatenate(world)


def camera_image(t_s: float, start_xy) -> np.ndarray:
    """The painted ground rendered through CAMERA_K from the camera pose at t (sky: black)."""
    rows, cols = np.mgrid[0 : IMAGE_HW[0], 0 : IMAGE_HW[1]]
    rays = np.stack(
        [(cols - CAMERA_K[0, 2]) / CAMERA_K[0, 0], (rows - CAMERA_K[1, 2]) / CAMERA_K[1, 1], np.ones(rows.shape)],
        axis=-1,
    ).reshape(-1, 3)
    T_world_optical = base_pose(t_s, start_xy) @ T_BASE_OPTICAL
    ranges, hit = _ground_hits(T_world_optical, rays, np.inf)
    ground = T_world_optical[:3, 3] + (rays * np.where(hit, ranges, 0)[:, None]) @ T_world_optical[:3, :3].T
    rgb = np.where(hit[:, None], paint_rgb(ground[:, 0], ground[:, 1]), 0.0)
    return np.round(rgb * 255).astype(np.uint8).reshape(*IMAGE_HW, 3)


def _tf_entry(parent, child, T):
    return parent, child, T[:3, 3], Rotation.from_matrix(T[:3, :3]).as_quat()


def write_painted_bag(path: Path, duration_s: float, start_xy, seed: int, with_camera: bool = True) -> dict:
    """A bag of the painted-ground drive; returns {scan stamp_ns: true world hits (n, 3)}."""
    rng = np.random.default_rng(seed)
    truth = {}
    with BagWriter(path) as bag:
        bag.write_tf_static(
            [
                _tf_entry("base_link", "lidar_link", T_BASE_LIDAR),
                _tf_entry("base_link", "camera_link", T_BASE_CAMERA_LINK),
                _tf_entry("camera_link", "camera_optical", _rigid([0, 0, 0], R_LINK_OPTICAL)),
            ]
        )
        for k in range(int(round(duration_s * LIDAR_HZ))):
            t0_s = k / LIDAR_HZ
            stamp = EPOCH_NS + int(round(t0_s * S))
            xyz, offsets, world = lidar_scan(t0_s, rng, start_xy)
            bag.write_pointcloud(TOPICS.lidar, stamp, "lidar_link", xyz, np.ones(len(xyz)), offsets)
            truth[stamp] = world
        for k in range(int(round(duration_s * CAMERA_HZ))):
            stamp = EPOCH_NS + int(round(k / CAMERA_HZ * S))
            bag.write_camera_info(
                TOPICS.camera_info, stamp, "camera_optical", IMAGE_HW[1], IMAGE_HW[0], CAMERA_K, np.zeros(5)
            )
            if with_camera:
                bag.write_image(TOPICS.camera, stamp, "camera_optical", camera_image(k / CAMERA_HZ, start_xy))
    return truth


def true_poses(duration_s: float, start_xy, first_s: float = 0.0) -> PoseSeries:
    """Ground-truth base poses at 50 Hz from first_s to 0.1 s past the last scan's sweep."""
    t = np.arange(first_s, duration_s + 0.1 + 1e-9, 0.02)
    T = np.stack([base_pose(s, start_xy) for s in t])
    quat = Rotation.from_matrix(T[:, :3, :3]).as_quat()
    return PoseSeries(EPOCH_NS + np.round(t * S).astype(np.int64), T[:, :3, 3], quat, "map", "base_link")


def synthetic_tc_map(start_xy) -> TCMap:
    """A normalised TC field on 0.2 m cells in a 2 m wide band around the drive, BGK-interpolated."""
    t = np.linspace(0.0, 3.0, 200)
    centre = np.stack([base_pose(s, start_xy)[:2, 3] for s in t])
    offsets = np.stack(np.meshgrid(np.arange(-5, 6), np.arange(-5, 6)), -1).reshape(-1, 2)
    cells = np.unique((np.floor(centre / 0.2).astype(int)[:, None, :] + offsets[None]).reshape(-1, 2), axis=0)
    x, y = (cells[:, 0] + 0.5) * 0.2, (cells[:, 1] + 0.5) * 0.2
    tc = 0.5 + 0.4 * np.sin(1.3 * x) * np.cos(0.9 * y)
    return interpolate_tc_grid(cells[:, 0], cells[:, 1], tc, 0.2, typed_config("labels.bgk", resolution_m=0.05))


# (route, split, duration_s, start_xy, poses start_s): the val route's poses start late,
# so its first scans are outside pose coverage.
ROUTES = [
    ("rocky-seg0000", "train", 2.0, (0.0, 0.0), 0.0),
    ("rocky-seg0001", "val", 1.5, (30.0, 5.0), 0.55),
    ("rocky-test00-2.00mps", "test", 1.5, (-20.0, 40.0), 0.0),
]
FAILED_ROUTE = "rocky-seg0002"


def _manifest_entry(route, split, bag, status="ok"):
    return {
        "terrain": "rocky",
        "route_id": route,
        "base_route_id": route.rsplit("-", 1)[0] if split == "test" else route,
        "split": split,
        "speed_mps": SPEED_MPS,
        "length_m": 3.0,
        "bag": bag,
        "status": status,
        "reason": None if status == "ok" else "stuck",
    }


def write_world(root: Path) -> dict:
    """bags + manifest, ground-truth TUM poses, TC maps and a normaliser under root/data."""
    data = root / "data"
    truth, entries = {}, []
    for seed, (route, split, duration_s, start_xy, first_s) in enumerate(ROUTES):
        truth[route] = write_painted_bag(data / "bags/rocky" / route, duration_s, start_xy, seed)
        write_tum(data / "odometry/rocky/ground_truth" / f"{route}.tum", true_poses(duration_s, start_xy, first_s))
        (data / "labels/rocky" / route).mkdir(parents=True)
        synthetic_tc_map(start_xy).save_npz(data / "labels/rocky" / route / "tc_map.npz")
        entries.append(_manifest_entry(route, split, route))
    entries.append(_manifest_entry(FAILED_ROUTE, "train", None, status="failed"))
    (data / "bags/rocky/manifest.json").write_text(json.dumps({"terrain": "rocky", "segments": entries}))
    (data / "labels/tc_normalizer.json").write_text(json.dumps({"lo": 0.0, "hi": 1.0}))
    return truth


def _dataset_group() -> list[str]:
    """`+dataset=default` until conf/config.yaml lists the dataset group."""
    return [] if "dataset" in compose(["experiment=smoke"]) else ["+dataset=default"]


def overrides(root: Path, *extra: str) -> list[str]:
    data = root / "data"
    return [
        "experiment=smoke",
        "only=rocky",
        "odometry.source=ground_truth",
        *_dataset_group(),
        f"paths.data={data}",
        f"paths.bags={data}/bags",
        f"paths.odometry={data}/odometry",
        f"paths.labels={data}/labels",
        f"paths.dataset={data}/dataset",
        f"paths.reports={root}/reports",
        f"paths.figures={root}/reports/figures",
        f"tracking.uri=sqlite:///{root}/mlflow.db",
        f"tracking.artifact_root={root}/mlartifacts",
        "dataset.image_hw=[60,80]",
        *([] if any(e.startswith("dataset.lidar_stride=") for e in extra) else ["dataset.lidar_stride=1"]),
        *extra,
    ]


# Single-scan frames, as before accumulation: the tests below check one scan's numbers.
SINGLE_SCAN = "dataset.accumulate.window_m=0"


@pytest.fixture(scope="module")
def world(tmp_path_factory):
    root = tmp_path_factory.mktemp("world")
    truth = write_world(root)
    cfg = compose(overrides(root, SINGLE_SCAN))
    summary = run_dataset_stage(cfg)
    return root, cfg, truth, summary


def _frames(cfg):
    dataset = ShardedDataset(cfg.dataset.out_dir)
    return dataset, [dataset[i] for i in range(len(dataset))]


def _world_points(frame) -> np.ndarray:
    """A frame's points in the world frame through its stored pose."""
    T = _rigid(frame.pose[:3], Rotation.from_quat(frame.pose[3:]).as_matrix())
    return frame.points[:, :3].astype(np.float64) @ T[:3, :3].T + T[:3, 3]


# ---- end to end ---------------------------------------------------------------------------


def test_every_ok_segment_gives_its_frames_with_the_manifests_split(world):
    root, cfg, truth, summary = world
    dataset, frames = _frames(cfg)
    by_route = {}
    for frame in frames:
        by_route.setdefault(frame.meta.route_id, []).append(frame)
    assert set(by_route) == {route for route, *_ in ROUTES}  # the failed segment has no frames
    for route, split, duration_s, _, first_s in ROUTES:
        assert {f.meta.split for f in by_route[route]} == {split}
        # every scan at or after the first pose: 20 / 15 scans, minus t0 = 0.0 ... 0.5 s on the val route
        expected = int(round(duration_s * LIDAR_HZ)) - int(np.ceil(first_s * LIDAR_HZ))
        assert len(by_route[route]) == expected
        assert [f.meta.stamp_ns for f in by_route[route]] == sorted(truth[route])[-expected:]
        assert all(
            f.meta.terrain == "rocky" and f.meta.bag == route and f.meta.speed_mps == SPEED_MPS for f in by_route[route]
        )
    assert summary["frames"] == {"train": 20, "val": 9, "test": 15, "total": 44}
    assert summary["scans"]["skipped_pose_not_covered"] == 6 and summary["scans"]["skipped_no_camera_frame"] == 0
    assert summary["segments"] == {"ok": 3, "without_frames": 0}


def test_metrics_file_holds_the_summary_and_the_duration(world):
    root, cfg, _, summary = world
    written = json.loads((root / "reports/metrics/dataset.json").read_text())
    assert written == summary and written["duration_s"] > 0
    assert 0 < written["coloured_point_fraction"] < 1 and 0 < written["labelled_cell_fraction"] < 1
    assert written["points_per_frame"]["min"] > 100


def test_points_are_deskewed_onto_the_true_ray_hits(world):
    _, cfg, truth, _ = world
    _, frames = _frames(cfg)
    worst_m = 0.0
    for frame in frames:
        distance_m, _ = cKDTree(truth[frame.meta.route_id][frame.meta.stamp_ns]).query(_world_points(frame))
        worst_m = max(worst_m, float(distance_m.max()))
    # Without deskew the last slice would be off by up to 2 m/s * 0.09 s = 0.18 m.
    assert worst_m < 2e-3


def test_points_lie_in_the_grid_box_and_images_are_resized(world):
    _, cfg, _, _ = world
    dataset, frames = _frames(cfg)
    grid = to_typed(cfg.bev, BevGrid, "bev")
    for frame in frames:
        assert inside_grid_box(frame.points[:, :3].astype(np.float64), grid).all()
        assert frame.image.shape == (60, 80, 3)
    assert dataset.image_hw == (60, 80)


def test_colours_are_the_paint_under_each_point(world):
    _, cfg, _, _ = world
    _, frames = _frames(cfg)
    errors, valid_total, n_total = [], 0, 0
    for frame in frames:
        valid = frame.points[:, 6] == 1.0
        assert np.all(frame.points[~valid, 3:6] == 0.0)
        world_xy = _world_points(frame)[valid, :2]
        errors.append(np.abs(frame.points[valid, 3:5] - paint_rgb(world_xy[:, 0], world_xy[:, 1])[:, :2]))
        valid_total += int(valid.sum())
        n_total += len(valid)
    errors = np.concatenate(errors)
    assert 0.1 < valid_total / n_total < 0.9
    # Half a pixel of ground is a centimetre or two at colour slopes of 0.3-0.4 per metre:
    # measured median 0.0012, 95th percentile 0.004. Ignoring the rover's motion between
    # scan and image (up to 0.2 m here) gives a 95th percentile of 0.054.
    assert np.median(errors) < 0.004 and np.percentile(errors, 95) < 0.012


def test_labels_are_the_bev_crop_of_the_map_at_the_frame_pose(world):
    _, cfg, _, _ = world
    _, frames = _frames(cfg)
    grid = to_typed(cfg.bev, BevGrid, "bev")
    labelled = 0
    for frame in frames[::5]:
        start_xy = {route: xy for route, _, _, xy, _ in ROUTES}[frame.meta.route_id]
        t_s = (frame.meta.stamp_ns - EPOCH_NS) / S
        np.testing.assert_allclose(frame.pose[:3], base_pose(t_s, start_xy)[:3, 3], atol=1e-4)
        tc_map = TCMap.load_npz(Path(cfg.paths.labels) / "rocky" / frame.meta.route_id / "tc_map.npz")
        label, mask = bev_label(
            tc_map, pose_xy_yaw(frame.pose), grid, cfg.labels.crop.sampling, cfg.labels.crop.fill_value
        )
        np.testing.assert_array_equal(frame.label, label)
        np.testing.assert_array_equal(frame.mask, mask)
        assert np.all((frame.label[frame.mask] >= 0) & (frame.label[frame.mask] <= 1))
        labelled += int(frame.mask.sum())
    assert labelled > 0


def _tree_bytes(folder: Path) -> dict[str, str]:
    return {
        str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(folder.rglob("*"))
        if p.is_file()
    }


def test_same_inputs_give_byte_identical_shards(world, tmp_path):
    root, cfg, _, _ = world
    # window_m = 0 is the single-scan dataset whatever the other accumulate keys say.
    again = compose(
        overrides(
            root,
            SINGLE_SCAN,
            "dataset.accumulate.voxel_m=1.0",
            "dataset.accumulate.scan_spacing_m=0.01",
            f"dataset.out_dir={tmp_path}/again",
            f"dataset.metrics_path={tmp_path}/m.json",
        )
    )
    summary = build_dataset(again)
    first, second = _tree_bytes(Path(cfg.dataset.out_dir)), _tree_bytes(tmp_path / "again")
    assert first == second and "index.json" in first and len(first) > 5
    # The index the builder wrote before accumulation existed: no accumulate entry.
    assert "accumulate" not in json.loads((tmp_path / "again/index.json").read_text())["metadata"]["dataset"]
    assert summary["past_scans_per_frame"] == 0 and summary["points_voxel_merged_fraction"] == 0


def test_one_and_two_jobs_give_the_same_shards_and_summary(world, tmp_path):
    root, cfg, _, summary = world
    assert int(cfg.collect.n_jobs) == 2  # the module's build read its segments in two processes
    serial = compose(
        overrides(
            root,
            SINGLE_SCAN,
            "collect.n_jobs=1",
            f"dataset.out_dir={tmp_path}/serial",
            f"dataset.metrics_path={tmp_path}/m.json",
        )
    )
    assert build_dataset(serial) == {k: v for k, v in summary.items() if k not in ("duration_s", "frames_per_s")}
    assert _tree_bytes(Path(cfg.dataset.out_dir)) == _tree_bytes(tmp_path / "serial")


def test_stride_and_point_cap(world, tmp_path):
    root, _, _, _ = world
    cfg = compose(
        overrides(
            root,
            "dataset.lidar_stride=3",
            "dataset.max_points_per_frame=200",
            f"dataset.out_dir={tmp_path}/d",
            f"dataset.metrics_path={tmp_path}/m.json",
        )
    )
    summary = build_dataset(cfg)
    # scans 0, 3, 6, ... of each bag: 7 of 20, 5 of 15 (minus 0 and 3: before the val poses), 5 of 15
    assert summary["frames"] == {"train": 7, "val": 3, "test": 5, "total": 15}
    assert summary["points_per_frame"]["max"] == 200 and summary["points_capped_fraction"] > 0


# ---- accumulated frames ----------------------------------------------------------------------

# At 2 m/s and 10 Hz scans are 0.2 m apart: a 0.9 m window holds the last 4 scans.
WINDOW_M, PAST_SCANS = 0.9, 4


@pytest.fixture(scope="module")
def accumulated(world):
    root = world[0]
    out = root / "accumulated"
    cfg = compose(
        overrides(
            root,
            f"dataset.accumulate.window_m={WINDOW_M}",
            f"dataset.out_dir={out}/dataset",
            f"dataset.metrics_path={out}/dataset.json",
        )
    )
    return cfg, build_dataset(cfg)


def _by_id(cfg) -> dict:
    return {frame.meta.frame_id: frame for frame in _frames(cfg)[1]}


def test_accumulated_frames_hold_their_scan_and_past_points_on_true_ray_hits(world, accumulated):
    _, single_cfg, truth, _ = world
    cfg, _ = accumulated
    grid = to_typed(cfg.bev, BevGrid, "bev")
    single, worst_m, n_past = _by_id(single_cfg), 0.0, 0
    for frame_id, frame in _by_id(cfg).items():
        own = single[frame_id].points
        # The frame's own scan stays as the single-scan dataset has it, first.
        np.testing.assert_array_equal(frame.points[: len(own)], own)
        scans = truth[frame.meta.route_id]
        past = [stamp for stamp in scans if 0 < frame.meta.stamp_ns - stamp <= PAST_SCANS * S / LIDAR_HZ + S // 100]
        past_xyz = _world_points(frame)[len(own) :]
        n_past += len(past_xyz)
        if len(past_xyz):
            distance_m, _ = cKDTree(np.concatenate([scans[t] for t in past])).query(past_xyz)
            worst_m = max(worst_m, float(distance_m.max()))
        assert inside_grid_box(frame.points[:, :3].astype(np.float64), grid).all()
    # Moved with the wrong pose (e.g. the current one), a point 0.2 m per scan off.
    assert n_past > 10_000 and worst_m < 2e-3


def test_past_points_keep_the_paint_their_own_camera_frame_saw(world, accumulated):
    single = _by_id(world[1])
    errors, valid = [], []
    for frame_id, frame in _by_id(accumulated[0]).items():
        past = frame.points[len(single[frame_id].points) :]
        ok = past[:, 6] == 1.0
        assert np.all(past[~ok, 3:6] == 0.0)
        world_xy = _world_points(frame)[len(single[frame_id].points) :][ok, :2]
        errors.append(np.abs(past[ok, 3:5] - paint_rgb(world_xy[:, 0], world_xy[:, 1])[:, :2]))
        valid.append(ok)
    errors, valid = np.concatenate(errors), np.concatenate(valid)
    assert 0.1 < valid.mean() < 0.9
    assert np.median(errors) < 0.004 and np.percentile(errors, 95) < 0.012  # as for the scan's own points


def test_every_frame_merges_the_scans_of_its_window(accumulated):
    _, summary = accumulated
    # min(k, 4) past scans for the k-th usable scan of a bag: train 20 frames 0+1+2+3+16*4 = 70,
    # val 9 (from 0.6 s, the first pose at 0.55 s) 6+5*4 = 26, test 15 6+11*4 = 50: 146 / 44.
    assert summary["frames"]["total"] == 44 and summary["past_scans_per_frame"] == round(146 / 44, 2)
    assert 0.3 < summary["past_point_fraction"] < 0.9 and summary["points_voxel_merged_fraction"] > 0.1


def test_strided_out_scans_still_serve_as_past_scans(world, tmp_path):
    cfg = compose(
        overrides(
            world[0],
            f"dataset.accumulate.window_m={WINDOW_M}",
            "dataset.lidar_stride=2",
            f"dataset.out_dir={tmp_path}/d",
            f"dataset.metrics_path={tmp_path}/m.json",
        )
    )
    summary = build_dataset(cfg)
    # Frames at scans 0, 2, 4, ...: train 10 frames 0+2+8*4 = 34, val 5 (scans 6-14) 0+2+3*4 = 14,
    # test 8 0+2+6*4 = 26: 74 / 23. Without the strided-out scans it would be 2 past scans at most.
    assert summary["frames"]["total"] == 23 and summary["past_scans_per_frame"] == round(74 / 23, 2)


def test_observed_fraction_is_the_share_of_labelled_cells_with_a_point(world, accumulated):
    from marstrav.labels.bev import observed_cells

    _, single_cfg, _, single_summary = world
    cfg, summary = accumulated
    grid = to_typed(cfg.bev, BevGrid, "bev")
    behind = grid.centres_x_m() < 0
    for frames_cfg, fractions in (
        (single_cfg, single_summary["observed_fraction"]),
        (cfg, summary["observed_fraction"]),
    ):
        seen, labelled, seen_behind, labelled_behind = 0, 0, 0, 0
        for frame in _frames(frames_cfg)[1]:
            hit = frame.mask & observed_cells(frame.points, grid)
            seen, labelled = seen + hit.sum(), labelled + frame.mask.sum()
            seen_behind, labelled_behind = seen_behind + hit[behind].sum(), labelled_behind + frame.mask[behind].sum()
        assert fractions["total"] == round(seen / labelled, 6)
        assert fractions["behind_x_lt_0m"] == round(seen_behind / labelled_behind, 6)
    # The painted world's LiDAR sees most cells in one scan; the last 4 scans fill many of the rest.
    single, merged = single_summary["observed_fraction"], summary["observed_fraction"]
    assert merged["total"] > single["total"] + 0.1 and merged["behind_x_lt_0m"] > single["behind_x_lt_0m"]


def test_accumulated_builds_are_byte_identical_and_record_their_window(world, accumulated, tmp_path):
    cfg, _ = accumulated
    again = compose(
        overrides(
            world[0],
            f"dataset.accumulate.window_m={WINDOW_M}",
            f"dataset.out_dir={tmp_path}/a",
            f"dataset.metrics_path={tmp_path}/m.json",
        )
    )
    build_dataset(again)
    assert _tree_bytes(Path(cfg.dataset.out_dir)) == _tree_bytes(tmp_path / "a")
    metadata = json.loads((tmp_path / "a/index.json").read_text())["metadata"]["dataset"]
    assert metadata["accumulate"] == {
        "window_m": WINDOW_M,
        "scan_spacing_m": 0.1,
        "voxel_m": 0.1,
        "odometer_bandwidth_s": 2.0,
    }


# ---- bad inputs --------------------------------------------------------------------------------


def _broken_copy(world, tmp_path) -> Path:
    root = tmp_path / "broken"
    shutil.copytree(world[0] / "data", root / "data", ignore=shutil.ignore_patterns("dataset"))
    return root


def _assert_nothing_written(root: Path) -> None:
    assert not (root / "data/dataset").exists()
    assert not any(p.name.startswith(".dataset") for p in (root / "data").iterdir())
    assert not (root / "reports/metrics/dataset.json").exists()


def test_a_manifest_without_an_ok_segment_is_an_input_error(world, tmp_path):
    root = _broken_copy(world, tmp_path)
    manifest = root / "data/bags/rocky/manifest.json"
    content = json.loads(manifest.read_text())
    content["segments"] = [{**s, "status": "failed", "bag": None} for s in content["segments"]]
    manifest.write_text(json.dumps(content))
    with pytest.raises(InputError, match="no segment was recorded") as err:
        run_dataset_stage(compose(overrides(root)))
    assert err.value.source == str(manifest)
    _assert_nothing_written(root)


@pytest.mark.parametrize(
    "missing, cause",
    [
        ("odometry/rocky/ground_truth/rocky-seg0001.tum", "cannot read TUM"),
        ("labels/rocky/rocky-seg0001/tc_map.npz", "missing TC map"),
    ],
)
def test_a_missing_pose_or_label_file_is_an_input_error(world, tmp_path, missing, cause):
    root = _broken_copy(world, tmp_path)
    (root / "data" / missing).unlink()
    with pytest.raises(InputError, match=cause) as err:
        run_dataset_stage(compose(overrides(root)))
    assert err.value.source == str(root / "data" / missing)
    _assert_nothing_written(root)


def test_a_bag_without_camera_frames_is_an_input_error(world, tmp_path):
    root = _broken_copy(world, tmp_path)
    bag = root / "data/bags/rocky/rocky-test00-2.00mps"
    shutil.rmtree(bag)
    write_painted_bag(bag, 0.5, (0.0, 0.0), seed=0, with_camera=False)
    with pytest.raises(InputError, match="no messages on /camera/color/image_raw") as err:
        run_dataset_stage(compose(overrides(root)))
    assert err.value.source == str(bag)
    _assert_nothing_written(root)


def test_the_stage_script_reports_bad_input_in_one_line(world, tmp_path):
    root = _broken_copy(world, tmp_path)
    (root / "data/labels/rocky/rocky-seg0000/tc_map.npz").unlink()
    result = subprocess.run(
        [sys.executable, str(REPO_ROOT / "pipelines/dataset.py"), *overrides(root)],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert result.returncode == 2, result.stderr
    last = result.stderr.strip().splitlines()[-1]
    assert last.startswith("error: ") and "rocky-seg0000/tc_map.npz: missing TC map" in last
    _assert_nothing_written(root)
