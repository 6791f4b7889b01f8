"""`marstrav predict`: a checkpoint over a bag -> OccupancyGrid costmaps, /tf, copied scans.

The bag: a rover drives an arc (1 m/s, 0.15 rad/s) over flat ground painted with a
smooth colour field; a LiDAR casts rays at the ground in 5 time slices per scan (10 Hz,
each slice from the pose of its own time), a camera renders the ground at every scan
stamp, and nav_msgs/Odometry gives the true pose at 50 Hz (so the scan stamps fall on
odometry samples). The network is the smoke experiment's, shrunk, from a random init
(head weights scaled so its costs spread over [0, 100]), saved as training saves it.
The BEV grid is 60 x 40 cells (x -2..10 m, y -4..4 m): a transposed costmap cannot
pass for the right one.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from marstrav.cli import main
from marstrav.io.bags import BagWriter, Topics
from marstrav.models.variants import variant_config
from marstrav.testing.config import TINY_ENCODER

S = 1_000_000_000
T0_NS = 1_700_000_000 * S
TOPICS = Topics()
ODOM_TOPIC = TOPICS.odometry
SPEED_MPS, YAW_RATE_RADPS, BASE_HEIGHT_M = 1.0, 0.15, 0.3
LIDAR_HZ, N_SCANS, SLICES, RAYS_PER_SLICE, MAX_RANGE_M = 10.0, 8, 5, 300, 15.0
IMAGE_HW = (48, 64)
CAMERA_K = np.array([[40.0, 0.0, 31.5], [0.0, 40.0, 23.5], [0.0, 0.0, 1.0]])
R_LINK_OPTICAL = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])

GRID = {"x_min_m": -2.0, "x_max_m": 10.0, "y_min_m": -4.0, "y_max_m": 4.0, "cell_size_m": 0.2}
NX, NY = 60, 40
TINY = [f"model.{k}=16" for k in ("pillar_channels", "fpn_channels", "film_hidden_channels", "head_channels")]
OVERRIDES = [
    "experiment=smoke",
    *[f"bev.{k}={v}" for k, v in GRID.items()],
    *TINY,
    *TINY_ENCODER,
    f"dataset.image_hw=[{IMAGE_HW[0]},{IMAGE_HW[1]}]",
]


def _rigid(xyz, R=np.eye(3)) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, xyz
    return T


T_BASE_LIDAR = _rigid([0.25, 0.0, 0.45], Rotation.from_euler("y", 15.0, degrees=True).as_matrix())
T_BASE_CAMERA_LINK = _rigid([0.3, 0.0, 1.2], Rotation.from_euler("y", 30.0, degrees=True).as_matrix())


def base_pose(t_s: float) -> np.ndarray:
    """T_odom_base at t: an arc of radius v / omega, level, starting along +x."""
    yaw, radius = YAW_RATE_RADPS * t_s, SPEED_MPS / YAW_RATE_RADPS
    xyz = [radius * np.sin(yaw), radius * (1 - np.cos(yaw)), BASE_HEIGHT_M]
    return _rigid(xyz, Rotation.from_euler("z", yaw).as_matrix())


def _ground_hits(T_world_sensor, directions, max_range_m):
    d_world = directions @ T_world_sensor[:3, :3].T
    with np.errstate(divide="ignore", invalid="ignore"):
        ranges = np.where(d_world[:, 2] < 0, -T_world_sensor[2, 3] / d_world[:, 2], np.inf)
    return ranges, ranges < max_range_m


def paint_rgb(x_m, y_m) -> np.ndarray:
    return np.stack(
        [0.5 + 0.4 * np.sin(2 * np.pi * x_m / 4.0), 0.5 + 0.4 * np.sin(2 * np.pi * y_m / 3.0), np.full_like(x_m, 0.3)],
        axis=-1,
    )


def lidar_scan(t0_s: float, rng):
    xyz, offsets = [], []
    for j in range(SLICES):
        t_s = t0_s + j / (LIDAR_HZ * SLICES)
        azimuth, elevation = rng.uniform(0, 2 * np.pi, RAYS_PER_SLICE), np.radians(rng.uniform(-52, 7, RAYS_PER_SLICE))
        directions = np.column_stack(
            [np.cos(elevation) * np.cos(azimuth), np.cos(elevation) * np.sin(azimuth), np.sin(elevation)]
        )
        ranges, hit = _ground_hits(base_pose(t_s) @ T_BASE_LIDAR, directions, MAX_RANGE_M)
        xyz.append(directions[hit] * ranges[hit, None])
        offsets.append(np.full(int(hit.sum()), t_s - t0_s))
    return np.concatenate(xyz), np.concatenate(offsets)


def camera_image(t_s: float) -> np.ndarray:
    rows, cols = np.mgrid[0 : IMAGE_HW[0], 0 : IMAGE_HW[1]]
    rays = np.stack(
        [(cols - CAMERA_K[0, 2]) / CAMERA_K[0, 0], (rows - CAMERA_K[1, 2]) / CAMERA_K[1, 1], np.ones(rows.shape)],
        axis=-1,
    ).reshape(-1, 3)
    T = base_pose(t_s) @ T_BASE_CAMERA_LINK @ _rigid([0, 0, 0], R_LINK_OPTICAL)
    ranges, hit = _ground_hits(T, rays, np.inf)
    ground = T[:3, 3] + (rays * np.where(hit, ranges, 0)[:, None]) @ T[:3, :3].T
    rgb = np.where(hit[:, None], paint_rgb(ground[:, 0], ground[:, 1]), 0.0)
    return np.round(rgb * 255).astype(np.uint8).reshape(*IMAGE_HW, 3)


def _tf(parent, child, T):
    return parent, child, T[:3, 3], Rotation.from_matrix(T[:3, :3]).as_quat()


def write_drive_bag(
    path: Path, topics: Topics = TOPICS, odom_span_s=(0.0, (N_SCANS + 1) / LIDAR_HZ), compressed=False
) -> Path:
    """The drive's bag; odometry at 50 Hz over odom_span_s (default: to 0.1 s past the last scan)."""
    rng = np.random.default_rng(0)
    with BagWriter(path, compressed_images=compressed) as bag:
        bag.write_tf_static(
            [
                _tf("base_link", "lidar_link", T_BASE_LIDAR),
                _tf("base_link", "camera_link", T_BASE_CAMERA_LINK),
                _tf("camera_link", "camera_optical", _rigid([0, 0, 0], R_LINK_OPTICAL)),
            ]
        )
        for k in range(N_SCANS):
            stamp = T0_NS + k * S // 10
            xyz, offsets = lidar_scan(k / LIDAR_HZ, rng)
            bag.write_pointcloud(topics.lidar, stamp, "lidar_link", xyz, np.ones(len(xyz)), offsets)
            bag.write_camera_info(
                topics.camera_info, stamp, "camera_optical", IMAGE_HW[1], IMAGE_HW[0], CAMERA_K, np.zeros(5)
            )
            bag.write_image(topics.camera, stamp, "camera_optical", camera_image(k / LIDAR_HZ))
        for k in range(int(round(odom_span_s[0] * 50)), int(round(odom_span_s[1] * 50)) + 1):
            T = base_pose(k / 50)
            bag.write_odometry(
                topics.odometry,
                T0_NS + k * S // 50,
                "odom",
                "base_link",
                T[:3, 3],
                Rotation.from_matrix(T[:3, :3]).as_quat(),
            )
    return path


def save_checkpoint(cfg, variant: str, path: Path, head_gain: float = 30.0) -> Path:
    """A random-init network of the variant, saved as CostmapModule saves best.ckpt."""
    import torch
    from hydra.utils import instantiate

    from marstrav.models.checkpoint import strip_frozen_encoder

    torch.manual_seed(0)
    network = instantiate(variant_config(cfg, variant))
    with torch.no_grad():
        network.head.predict.weight.mul_(head_gain)  # costs spread over [0, 1], not all near 0.5
    checkpoint = {"state_dict": {f"network.{k}": v for k, v in network.state_dict().items()}}
    strip_frozen_encoder(checkpoint, None if network.image_encoder is None else network.image_encoder.cache_key())
    path.parent.mkdir(parents=True, exist_ok=True)
    torch.save(checkpoint, path)
    return path


def predict(bag, model, out, *options, overrides=OVERRIDES) -> int:
    return main(
        ["predict", str(bag), "--model", str(model), "--out", str(out), "--poses", "odom", *options, "--", *overrides]
    )


def read_mcap(path: Path) -> dict[str, list]:
    """{topic: [(log_time_ns, decoded message)]} with the mcap package's own ROS 2 decoder."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    topics: dict[str, list] = {}
    with open(path, "rb") as f:
        for _, channel, message, decoded in make_reader(
            f, decoder_factories=[DecoderFactory()]
        ).iter_decoded_messages():
            topics.setdefault(channel.topic, []).append((message.log_time, decoded))
    return topics


def one_line_error(capsys) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    errors = [line for line in err if line.startswith("error: ")]
    assert len(errors) == 1, err
    return errors[0]


@pytest.fixture(scope="module")
def world(tmp_path_factory):
    from marstrav.config import compose

    root = tmp_path_factory.mktemp("predict")
    cfg = compose(OVERRIDES)
    bag = write_drive_bag(root / "drive")
    model = save_checkpoint(cfg, "full", root / "models/full/checkpoints/best.ckpt")
    return root, cfg, bag, model


@pytest.fixture(scope="module")
def predicted(world):
    """Every 2nd scan, at most 3: scans 0, 2, 4."""
    root, _, bag, model = world
    out = root / "out"
    assert predict(bag, model, out, "--every", "2", "--max-frames", "3") == 0
    return out, read_mcap(out / "costmaps.mcap")


PREDICTED_STAMPS = [T0_NS + k * S // 10 for k in (0, 2, 4)]


# ---- the encoding, worked by hand ------------------------------------------------------


def test_occupancy_data_is_x_fastest_rounded_percent_and_minus_one_unknown():
    from marstrav.predict import occupancy_data

    # a[i, j]: i along x (3 cells), j along y (2 cells)
    a = np.array([[0.0, 0.5], [0.123, 1.0], [np.nan, 0.996]])
    np.testing.assert_array_equal(occupancy_data(a), [0, 12, -1, 50, 100, 100])  # row j = 0, then j = 1
    unknown = np.array([[False, True], [False, False], [False, False]])
    np.testing.assert_array_equal(occupancy_data(a, unknown), [0, 12, -1, -1, 100, 100])
    assert occupancy_data(a).dtype == np.int8


def test_the_variant_comes_from_the_checkpoint_folder(tmp_path):
    from marstrav.errors import InputError
    from marstrav.predict import checkpoint_variant

    variants = ["full", "no_color", "no_image_encoder"]
    assert checkpoint_variant(Path("data/models/no_color/checkpoints/best.ckpt"), variants, None) == "no_color"
    assert checkpoint_variant(Path("elsewhere/model.ckpt"), variants, None) == "full"
    assert checkpoint_variant(Path("data/models/no_color/checkpoints/best.ckpt"), variants, "full") == "full"
    with pytest.raises(InputError, match="not a configured variant"):
        checkpoint_variant(Path("x.ckpt"), variants, "tiny")


# ---- the costmap bag -------------------------------------------------------------------


def test_costmaps_are_occupancy_grids_on_the_bev_grid_at_the_predicted_scan_stamps(predicted):
    out, topics = predicted
    costmaps = topics["/costmap"]
    assert [t for t, _ in costmaps] == PREDICTED_STAMPS
    for _, msg in costmaps:
        stamp = msg.header.stamp.sec * S + msg.header.stamp.nanosec
        assert stamp in PREDICTED_STAMPS and msg.header.frame_id == "base_link"
        info = msg.info
        assert (info.width, info.height) == (NX, NY)
        assert info.resolution == pytest.approx(GRID["cell_size_m"])
        assert (info.origin.position.x, info.origin.position.y, info.origin.position.z) == (-2.0, -4.0, 0.0)
        assert (
            info.origin.orientation.x,
            info.origin.orientation.y,
            info.origin.orientation.z,
            info.origin.orientation.w,
        ) == (0.0, 0.0, 0.0, 1.0)
        data = np.asarray(msg.data, dtype=np.int64)
        assert len(data) == NX * NY
        assert np.all((data == -1) | ((data >= 0) & (data <= 100)))
        assert len(np.unique(data)) > 5  # spread, so the axis-order test below has teeth
    report = json.loads((out / "predict_report.json").read_text())
    assert report["costmaps"] == 3 and report["variant"] == "full" and report["options"]["every"] == 2
    assert (out / "costmaps.png").stat().st_size > 20_000
    assert sorted(p.name for p in out.iterdir()) == [
        "costmaps.mcap",
        "costmaps.png",
        "metadata.yaml",
        "predict_report.json",
    ]


def test_the_costs_are_the_networks_output_of_the_same_frame(world, predicted):
    """Frame 0 (no past sweeps) built from the bag with the dataset's single-scan steps
    and put through the network here: its OccupancyGrid is round(100 p), x fastest."""
    import torch
    from hydra.utils import instantiate

    from marstrav.data.build import BagRig, BuildCounts, Segment, build_context, frame_points
    from marstrav.data.colour import stored_image
    from marstrav.io.bags import iter_images, iter_pointclouds, read_odometry
    from marstrav.models.checkpoint import load_network_weights

    _, cfg, bag, model = world
    _, topics = predicted
    ctx = build_context(cfg, [Segment("t", "r", "r", "test", 0.0, "b", bag, Path("-"))], TOPICS)
    poses, rig = read_odometry(bag, ODOM_TOPIC), BagRig(bag, TOPICS, "base_link")
    cloud, image = next(iter_pointclouds(bag, TOPICS.lidar)), next(iter_images(bag, TOPICS.camera))
    points = frame_points(
        cloud, poses, rig.extrinsic("lidar_link", TOPICS.lidar), image, rig.camera, ctx, "f", BuildCounts()
    )
    rgb = stored_image(image.rgb, ctx.image_hw).astype(np.float32) / 255.0
    network = load_network_weights(instantiate(variant_config(cfg, "full")), model).eval()
    with torch.no_grad():
        p = network(
            torch.from_numpy(np.ascontiguousarray(points[None, :, :6])),
            torch.ones(1, len(points), dtype=torch.bool),
            image=torch.from_numpy(rgb).permute(2, 0, 1)[None],
        )[0].numpy()
    assert p.shape == (NX, NY)
    grid = topics["/costmap"][0][1]
    rows = np.asarray(grid.data, dtype=np.int64).reshape(grid.info.height, grid.info.width)  # [y row, x col]
    np.testing.assert_array_equal(rows.T, np.rint(100 * p))  # cell (i, j) = data[j * width + i]


def test_only_observed_marks_cells_without_points_unknown_where_the_points_lie(world, tmp_path):
    """Geometry alone: the known cells are those whose x/y square (origin + col/row cells) holds a point."""
    from marstrav.data.build import BagRig, BuildCounts, Segment, build_context, frame_points
    from marstrav.io.bags import iter_images, iter_pointclouds, read_odometry

    _, cfg, bag, model = world
    assert predict(bag, model, tmp_path / "out", "--max-frames", "1", "--only-observed") == 0
    grid = read_mcap(tmp_path / "out/costmaps.mcap")["/costmap"][0][1]
    ctx = build_context(cfg, [Segment("t", "r", "r", "test", 0.0, "b", bag, Path("-"))], TOPICS)
    rig = BagRig(bag, TOPICS, "base_link")
    points = frame_points(
        next(iter_pointclouds(bag, TOPICS.lidar)),
        read_odometry(bag, ODOM_TOPIC),
        rig.extrinsic("lidar_link", TOPICS.lidar),
        next(iter_images(bag, TOPICS.camera)),
        rig.camera,
        ctx,
        "f",
        BuildCounts(),
    )
    info = grid.info
    # in the points' float32, as the pillars bin them
    col = np.floor((points[:, 0] - np.float32(info.origin.position.x)) / np.float32(info.resolution)).astype(int)
    row = np.floor((points[:, 1] - np.float32(info.origin.position.y)) / np.float32(info.resolution)).astype(int)
    inside = (col >= 0) & (col < info.width) & (row >= 0) & (row < info.height)
    expected = np.zeros((info.height, info.width), bool)
    expected[row[inside], col[inside]] = True
    known = np.asarray(grid.data).reshape(info.height, info.width) >= 0
    assert 20 < expected.sum() < expected.size / 2  # the points cover part of the grid, ahead of the rover
    np.testing.assert_array_equal(known, expected)


def test_tf_holds_the_odometry_pose_at_each_costmap_stamp(predicted):
    _, topics = predicted
    tf = topics["/tf"]
    assert [t for t, _ in tf] == PREDICTED_STAMPS
    for log_ns, msg in tf:
        (transform,) = msg.transforms
        assert (transform.header.frame_id, transform.child_frame_id) == ("odom", "base_link")
        assert transform.header.stamp.sec * S + transform.header.stamp.nanosec == log_ns
        T = base_pose((log_ns - T0_NS) / S)
        t, q = transform.transform.translation, transform.transform.rotation
        np.testing.assert_allclose([t.x, t.y, t.z], T[:3, 3], atol=1e-9)
        expected_q = Rotation.from_matrix(T[:3, :3]).as_quat()
        assert abs(np.dot([q.x, q.y, q.z, q.w], expected_q)) == pytest.approx(1.0, abs=1e-12)  # q ~ -q


def test_the_predicted_scans_and_the_static_transforms_are_copied(world, predicted):
    from marstrav.io.bags import iter_pointclouds, read_tf_static

    _, _, bag, _ = world
    out, topics = predicted
    assert [t for t, _ in topics[TOPICS.lidar]] == PREDICTED_STAMPS
    original = list(iter_pointclouds(bag, TOPICS.lidar))
    copied = list(iter_pointclouds(out, TOPICS.lidar))  # OUT is a rosbag2 folder too
    assert [c.stamp_ns for c in copied] == PREDICTED_STAMPS
    for cloud, k in zip(copied, (0, 2, 4)):
        np.testing.assert_array_equal(cloud.xyz, original[k].xyz)
        np.testing.assert_array_equal(cloud.time_offset_s, original[k].time_offset_s)
    assert "/tf_static" in topics
    before, after = read_tf_static(bag), read_tf_static(out)
    assert before.keys() == after.keys()
    for key in before:
        np.testing.assert_allclose(after[key], before[key])


def test_renamed_topics_work_with_the_topic_options(world, tmp_path):
    _, cfg, _, model = world
    renamed = Topics(
        lidar="/ouster/points",
        camera="/front/image/compressed",
        camera_info="/front/camera_info",
        odometry="/rover/odom",
    )
    bag = write_drive_bag(tmp_path / "renamed", renamed, compressed=True)
    out = tmp_path / "out"
    assert (
        predict(
            bag,
            model,
            out,
            "--lidar-topic",
            renamed.lidar,
            "--camera-topic",
            renamed.camera,
            "--camera-info-topic",
            renamed.camera_info,
            "--odom-topic",
            renamed.odometry,
            "--every",
            "3",
        )
        == 0
    )
    topics = read_mcap(out / "costmaps.mcap")
    stamps = [T0_NS + k * S // 10 for k in (0, 3, 6)]
    assert [t for t, _ in topics["/costmap"]] == stamps
    assert [t for t, _ in topics[renamed.lidar]] == stamps
    assert TOPICS.lidar not in topics


def test_a_registered_mlflow_model_predicts_what_its_checkpoint_does(world, predicted, tmp_path):
    """--model models:/marstrav-costmap@full: the checkpoint's weights logged as training logs
    them (marstrav.models.mlflow_model), same options: the same costmaps, from its logged config."""
    import torch
    from hydra.utils import instantiate

    from marstrav.models.checkpoint import load_network_weights
    from marstrav.models.mlflow_model import log_costmap_model
    from marstrav.tracking import stage_run

    _, cfg, bag, model = world
    store = [f"tracking.uri=sqlite:///{tmp_path}/mlflow.db", f"tracking.artifact_root={tmp_path}/mlartifacts"]
    logged = cfg.copy()
    logged.tracking.uri, logged.tracking.artifact_root = store[0].split("=", 1)[1], store[1].split("=", 1)[1]
    with stage_run(logged, "train", run_name="train@full"):
        log_costmap_model(
            load_network_weights(instantiate(variant_config(cfg, "full")), model),
            variant_config(cfg, "full"),
            torch.load(model, weights_only=True),
            "full",
        )
    out = tmp_path / "out"
    # the config names another network width: the model brings its own
    assert (
        predict(
            bag,
            "models:/marstrav-costmap@full",
            out,
            "--every",
            "2",
            "--max-frames",
            "3",
            overrides=[*OVERRIDES, *store, "model.head_channels=8"],
        )
        == 0
    )
    expected, got = predicted[1]["/costmap"], read_mcap(out / "costmaps.mcap")["/costmap"]
    assert [t for t, _ in got] == [t for t, _ in expected] == PREDICTED_STAMPS
    for (_, a), (_, b) in zip(got, expected):
        assert list(a.data) == list(b.data)
    report = json.loads((out / "predict_report.json").read_text())
    assert (report["model"], report["variant"]) == ("models:/marstrav-costmap@full", "full")


# ---- bad input: one line, exit 2, no OUT --------------------------------------------------


def _bad_inputs(root: Path, cfg, bag: Path, model: Path) -> dict:
    garbage = root / "garbage.ckpt"
    garbage.write_bytes(b"not a checkpoint")
    other = save_checkpoint(cfg, "no_image_encoder", root / "other/no_image_encoder.ckpt")
    late = write_drive_bag(root / "late_poses", odom_span_s=(1.0, 1.5))  # poses start after the last scan
    return {
        "missing bag": ([root / "nowhere", model], f"error: {root / 'nowhere'}: no such bag"),
        "missing checkpoint": ([bag, root / "none.ckpt"], f"error: {root / 'none.ckpt'}: checkpoint does not exist"),
        "unreadable checkpoint": ([bag, garbage], f"error: {garbage}: cannot read the checkpoint"),
        "incompatible checkpoint": (
            [bag, other, "--variant", "full"],
            f"error: {other}: does not fit the 'full' network",
        ),
        "no mlflow store": (
            [bag, "models:/marstrav-costmap@full", "--config-override", f"tracking.uri=sqlite:///{root}/none.db"],
            f"error: models:/marstrav-costmap@full: no MLflow store at sqlite:///{root}/none.db",
        ),
        "missing topic": (
            [bag, model, "--lidar-topic", "/ouster/points"],
            f"error: {bag}: no messages on /ouster/points (lidar: set --lidar-topic)",
        ),
        "too few frames": ([late, model], f"error: {late}: too few frames: none of {N_SCANS} LiDAR scans"),
    }


def test_bad_inputs_are_one_line_errors_and_leave_no_output(world, tmp_path, capsys):
    _, cfg, bag, model = world
    for case, (argv, expected) in _bad_inputs(tmp_path, cfg, bag, model).items():
        out = tmp_path / "out"
        assert predict(argv[0], argv[1], out, *argv[2:]) == 2, case
        line = one_line_error(capsys)
        assert line.startswith(expected), (case, line)
        assert not out.exists(), case
        assert not [p for p in tmp_path.iterdir() if p.name.startswith(".out")], case  # no scratch left


def test_the_command_line_help_lists_the_predict_options(capsys):
    with pytest.raises(SystemExit) as exit_:
        main(["predict", "--help"])
    assert exit_.value.code == 0
    text = " ".join(capsys.readouterr().out.split())
    for option in (
        "--model",
        "--out",
        "--variant",
        "--lidar-topic",
        "--camera-topic",
        "--camera-info-topic",
        "--imu-topic",
        "--odom-topic",
        "--poses",
        "--every",
        "--max-frames",
        "--only-observed",
        "--config-override",
        "MLflow model URIs",
    ):
        assert option in text
