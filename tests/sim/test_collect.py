"""The simulate stage: bags and manifest, shards through Hydra's joblib launcher,
bags readable by a reader other than rosbags, failures recorded, nothing partial."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

from marstrav.config import REPO_ROOT, compose
from marstrav.testing.config import typed_config

SMALL_ROUTES = [
    "routes.training.count=2",
    "routes.test.count=2",
    "routes.test.speeds_mps=[0.6,0.9]",
    "routes.training.speeds_mps=[0.9]",
]


def _paths(root: Path) -> list[str]:
    return [
        f"paths.data={root}/data",
        f"paths.terrain={root}/data/terrain",
        f"paths.bags={root}/data/bags",
        f"paths.reports={root}/reports",
        f"paths.figures={root}/reports/figures",
        f"tracking.uri=sqlite:///{root}/mlflow.db",
        f"tracking.artifact_root={root}/art",
    ]


def _run(script: str, args: list[str], cwd: Path) -> subprocess.CompletedProcess:
    result = subprocess.run(
        [sys.executable, str(REPO_ROOT / "pipelines" / script), *args],
        cwd=cwd,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert result.returncode == 0, result.stderr[-3000:]
    return result


@pytest.fixture(scope="module")
def collected(tmp_path_factory):
    """One terrain, collected twice: in one process, and as two joblib-launched shards."""
    root = tmp_path_factory.mktemp("sim")
    single, sharded = root / "single", root / "sharded"
    _run("terrain.py", ["experiment=smoke", "only=rocky", *_paths(single)], root)
    (sharded / "data").mkdir(parents=True)
    import shutil

    shutil.copytree(single / "data" / "terrain", sharded / "data" / "terrain")
    common = ["experiment=smoke", "only=rocky", *SMALL_ROUTES]
    _run("simulate.py", [*common, *_paths(single)], root)
    _run(
        "simulate.py",
        [
            "-m",
            "hydra/launcher=joblib",
            "hydra.launcher.n_jobs=2",
            "collect.n_jobs=1",
            "collect.shard.count=2",
            "collect.shard.index=0,1",
            *common,
            *_paths(sharded),
        ],
        root,
    )
    return single / "data" / "bags" / "rocky", sharded / "data" / "bags" / "rocky"


def test_two_shards_give_the_same_bags_as_one_process(collected):
    single, sharded = collected
    manifest = json.loads((single / "manifest.json").read_text())
    assert json.loads((sharded / "manifest.json").read_text()) == manifest
    ok = [e for e in manifest["segments"] if e["status"] == "ok"]
    assert len(ok) >= 4
    for entry in ok:
        a = sorted((single / entry["bag"]).glob("*.mcap"))
        b = sorted((sharded / entry["bag"]).glob("*.mcap"))
        assert len(a) == 1 and a[0].read_bytes() == b[0].read_bytes(), entry["route_id"]


def test_manifest_lists_every_segment_with_terrain_route_speed_split(collected):
    manifest = json.loads((collected[0] / "manifest.json").read_text())
    plan = json.loads((collected[0] / "routes.json").read_text())
    assert {e["route_id"] for e in manifest["segments"]} == {r["route_id"] for r in plan["routes"]}
    for entry in manifest["segments"]:
        assert entry["terrain"] == "rocky" and entry["split"] in ("train", "val", "test")
        assert entry["speed_mps"] > 0 and (entry["bag"] is None) == (entry["status"] != "ok")
    assert {e["speed_mps"] for e in manifest["segments"] if e["split"] == "test"} == {0.6, 0.9}
    assert set(manifest["unit_coverage"]["train"]) == {"bedrock", "regolith", "sand", "rock"}


def _messages(bag_dir: Path):
    (mcap_file,) = bag_dir.glob("*.mcap")
    with open(mcap_file, "rb") as handle:
        reader = make_reader(handle, decoder_factories=[DecoderFactory()])
        for schema, channel, message, ros in reader.iter_decoded_messages():
            yield schema.name, channel.topic, message.log_time, ros


def test_a_bag_reads_with_the_mcap_package(collected):
    cfg = compose(["experiment=smoke"])
    manifest = json.loads((collected[0] / "manifest.json").read_text())
    entry = next(e for e in manifest["segments"] if e["status"] == "ok")
    by_topic: dict[str, list] = {}
    types = {}
    for schema, topic, _log_time, ros in _messages(collected[0] / entry["bag"]):
        types[topic] = schema
        by_topic.setdefault(topic, []).append(ros)
    topics = cfg.topics
    assert types[topics.lidar] == "sensor_msgs/msg/PointCloud2"
    assert types[topics.imu] == "sensor_msgs/msg/Imu"
    assert types[topics.camera] == "sensor_msgs/msg/CompressedImage"
    assert types[topics.camera_info] == "sensor_msgs/msg/CameraInfo"
    assert types[topics.odometry] == "nav_msgs/msg/Odometry"
    assert types[topics.tf_static] == types[topics.tf] == "tf2_msgs/msg/TFMessage"
    stamps = {
        t: np.array([m.header.stamp.sec * 10**9 + m.header.stamp.nanosec for m in msgs])
        for t, msgs in by_topic.items()
        if t not in (topics.tf_static, topics.tf)
    }
    for topic, s in stamps.items():
        assert np.all(np.diff(s) > 0), f"{topic} stamps not strictly increasing"
    imu_hz = 1e9 / np.diff(stamps[topics.imu]).mean()
    lidar_hz = 1e9 / np.diff(stamps[topics.lidar]).mean()
    assert imu_hz == pytest.approx(200.0, rel=0.01)
    assert lidar_hz == pytest.approx(cfg.sensors.lidar.rate_hz, rel=0.01)
    cloud = by_topic[topics.lidar][len(by_topic[topics.lidar]) // 2]
    names = [f.name for f in cloud.fields]
    assert names[:4] == ["x", "y", "z", "intensity"] and "time" in names
    points = np.frombuffer(bytes(cloud.data), dtype=np.float32).reshape(-1, cloud.point_step // 4)[:, :3]
    rng = np.linalg.norm(points, axis=1)
    elevation = np.degrees(np.arcsin(points[:, 2] / rng))
    lidar = cfg.sensors.lidar
    assert rng.min() >= lidar.range_min_m - 0.1 and rng.max() <= lidar.range_max_m + 0.1
    assert elevation.min() >= lidar.elevation_min_deg - 0.5 and elevation.max() <= lidar.elevation_max_deg + 0.5
    frames = {t.child_frame_id for msg in by_topic[topics.tf_static] for t in msg.transforms}
    assert {
        cloud.header.frame_id,
        by_topic[topics.imu][0].header.frame_id,
        by_topic[topics.camera][0].header.frame_id,
    } <= frames
    # /tf: map -> base_link at every ground-truth stamp, at the ground truth's position
    tf = [t for msg in by_topic[topics.tf] for t in msg.transforms]
    assert len(tf) == len(by_topic[topics.tf]) == len(by_topic[topics.odometry])
    assert {(t.header.frame_id, t.child_frame_id) for t in tf} == {("map", "base_link")}
    tf_stamps = np.array([t.header.stamp.sec * 10**9 + t.header.stamp.nanosec for t in tf])
    assert np.array_equal(tf_stamps, stamps[topics.odometry])
    tf_xyz = np.array([[t.transform.translation.x, t.transform.translation.y, t.transform.translation.z] for t in tf])
    odom_xyz = np.array(
        [[o.pose.pose.position.x, o.pose.pose.position.y, o.pose.pose.position.z] for o in by_topic[topics.odometry]]
    )
    assert np.array_equal(tf_xyz, odom_xyz) and np.ptp(odom_xyz[:, 0]) + np.ptp(odom_xyz[:, 1]) > 1.0
    # IMU covariances: the configured white noise, squared; no orientation
    imu = by_topic[topics.imu][0]
    assert np.allclose(
        imu.linear_acceleration_covariance, np.diag([cfg.sensors.imu.accel_noise_std_mps2**2] * 3).ravel()
    )
    assert np.allclose(imu.angular_velocity_covariance, np.diag([cfg.sensors.imu.gyro_noise_std_rps**2] * 3).ravel())
    assert imu.orientation_covariance[0] == -1.0


def test_a_route_off_the_map_fails_and_leaves_no_bag(tmp_path, collected):
    from marstrav.io.bags import Topics
    from marstrav.sim.collect import drive_route
    from marstrav.sim.routes import Route
    from marstrav.sim.stage import _world, sim_configs

    cfg = compose(["experiment=smoke"])
    terrain_dir = collected[0].parent.parent / "terrain" / "rocky"
    world, rover, sensors = _world(str(terrain_dir), *sim_configs(cfg)[:3])
    # start 2 m inside the west edge and head west, out of the 24 m map
    waypoints = np.column_stack([np.linspace(-9.0, -16.0, 29), np.zeros(29)])
    route = Route("rocky-off", "rocky-off", "train", waypoints, np.pi, 0.9, 7.0, {})
    result = drive_route(world, rover, sensors, route, Topics(), typed_config("collect"), 0, tmp_path / "rocky-off")
    assert result.status == "failed" and result.reason.startswith("left the map")
    assert not (tmp_path / "rocky-off").exists()
    assert not list(tmp_path.iterdir())


def test_a_corrupt_terrain_is_a_one_line_error(tmp_path, collected):
    import shutil

    root = tmp_path / "p"
    shutil.copytree(collected[0].parent.parent / "terrain", root / "data" / "terrain")
    (root / "data" / "terrain" / "rocky" / "dtm.tif").write_bytes(b"II*\x00garbage")
    result = subprocess.run(
        [sys.executable, str(REPO_ROOT / "pipelines/simulate.py"), "experiment=smoke", "only=rocky", *_paths(root)],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert result.returncode == 2
    assert result.stderr.strip().splitlines()[-1].startswith(f"error: {root}/data/terrain/rocky/dtm.tif: ")
    assert not (root / "data" / "bags" / "rocky" / "manifest.json").exists()


def test_a_bad_sensor_value_is_one_line_before_anything_is_written(tmp_path, collected):
    import shutil

    root = tmp_path / "p"
    shutil.copytree(collected[0].parent.parent / "terrain", root / "data" / "terrain")
    result = subprocess.run(
        [
            sys.executable,
            str(REPO_ROOT / "pipelines/simulate.py"),
            "experiment=smoke",
            "only=rocky",
            "sensors.lidar.points_per_s=abc",
            *_paths(root),
        ],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert result.returncode == 2, result.stderr[-2000:]
    assert (
        result.stderr.strip().splitlines()[-1]
        == "error: sensors.lidar.points_per_s: Value 'abc' of type 'str' could not be converted to Float"
    )
    assert not (root / "data" / "bags").exists()  # not even routes.json


def _descendants(pid: int) -> set[int]:
    """Child processes of pid, recursively, from /proc (what joblib's workers are)."""
    found, todo = set(), [pid]
    while todo:
        for children in Path(f"/proc/{todo.pop()}/task").glob("*/children"):
            try:
                kids = {int(k) for k in children.read_text().split()}
            except OSError:  # the task ended meanwhile
                continue
            todo += sorted(kids - found)
            found |= kids
    return found


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


def test_sigterm_stops_every_worker_and_the_rerun_gives_the_same_bags(tmp_path, collected):
    """Acceptance 3 of the faults issue: SIGTERM to simulate with 2 jobs, then a rerun."""
    import shutil
    import signal
    import time

    import mlflow

    root = tmp_path / "p"
    shutil.copytree(collected[0].parent.parent / "terrain", root / "data" / "terrain")
    bags = root / "data" / "bags" / "rocky"
    argv = [
        sys.executable,
        str(REPO_ROOT / "pipelines/simulate.py"),
        "experiment=smoke",
        "only=rocky",
        "collect.n_jobs=2",
        *SMALL_ROUTES,
        *_paths(root),
    ]
    stage = subprocess.Popen(argv, cwd=tmp_path, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 300
    while not list(bags.glob(".*.partial-*")) and time.monotonic() < deadline and stage.poll() is None:
        time.sleep(0.05)  # until a worker is writing a bag
    assert stage.poll() is None, "the stage ended before a bag was begun"
    time.sleep(1.0)
    workers = _descendants(stage.pid)
    assert workers, "no worker processes seen"
    stage.send_signal(signal.SIGTERM)
    stderr = stage.communicate(timeout=60)[1]
    assert stage.returncode == 128 + signal.SIGTERM, stderr[-2000:]
    assert stderr.strip().splitlines()[-1] == "error: stopped by SIGTERM; run the stage again to resume"
    time.sleep(10)
    assert [pid for pid in workers if _alive(pid)] == []
    assert list(bags.glob(".*.partial-*")) == []

    mlflow.set_tracking_uri(f"sqlite:///{root}/mlflow.db")
    (run,) = mlflow.search_runs(search_all_experiments=True, output_format="list")
    assert run.info.status == "KILLED"

    _run("simulate.py", argv[2:], tmp_path)
    assert list(bags.glob(".*.partial-*")) == []
    expected = {p.relative_to(collected[0]): p.read_bytes() for p in sorted(collected[0].rglob("*")) if p.is_file()}
    got = {p.relative_to(bags): p.read_bytes() for p in sorted(bags.rglob("*")) if p.is_file()}
    assert got.keys() == expected.keys()
    assert [str(name) for name in expected if got[name] != expected[name]] == []


def test_a_full_disk_while_driving_is_one_line_and_leaves_no_partial_bag(tmp_path, collected, monkeypatch):
    import errno
    import os
    import shutil

    from marstrav.errors import InputError
    from marstrav.sim import stage

    root = tmp_path / "p"
    shutil.copytree(collected[0].parent.parent / "terrain", root / "data" / "terrain")
    bags = root / "data" / "bags" / "rocky"

    def drive_until_the_disk_fills(*args):
        bag = Path(args[-1])
        partial = bag.parent / f".{bag.name}.partial-x"
        partial.mkdir(parents=True)
        (partial / "half.mcap").write_bytes(b"\0" * 1000)
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(partial / "half.mcap"))

    monkeypatch.setattr(stage, "_drive_one", drive_until_the_disk_fills)
    cfg = compose(["experiment=smoke", "only=rocky", "collect.n_jobs=1", *SMALL_ROUTES, *_paths(root)])
    with pytest.raises(InputError) as error:
        stage.collect_terrain(cfg, "rocky")
    assert str(error.value).endswith("half.mcap: cannot write the bags: No space left on device")
    assert list(bags.glob(".*.partial-*")) == []
    assert not (bags / "manifest.json").exists()
