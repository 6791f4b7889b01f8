"""The odometry, labels and label_quality stages on freshly simulated bags (smoke terrain)."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from marstrav.config import REPO_ROOT, compose
from marstrav.labels.bgk import TCMap
from marstrav.labels.normalize import TCNormalizer

ROUTES = ["routes.training.count=3", "routes.test.count=2", "routes.test.speeds_mps=[0.5,1.0]"]


def _overrides(root: Path) -> list[str]:
    return [
        "experiment=smoke",
        "~terrains.plains",
        *ROUTES,
        f"paths.data={root}/data",
        f"paths.terrain={root}/data/terrain",
        f"paths.bags={root}/data/bags",
        f"paths.odometry={root}/data/odometry",
        f"paths.labels={root}/data/labels",
        f"paths.reports={root}/reports",
        f"paths.figures={root}/reports/figures",
        f"tracking.uri=sqlite:///{root}/mlflow.db",
        f"tracking.artifact_root={root}/art",
    ]


@pytest.fixture(scope="module")
def staged(tmp_path_factory):
    root = tmp_path_factory.mktemp("stages")
    for script in ("terrain.py", "simulate.py", "odometry.py", "labels.py", "label_quality.py"):
        result = subprocess.run(
            [sys.executable, str(REPO_ROOT / "pipelines" / script), *_overrides(root)],
            cwd=root,
            capture_output=True,
            text=True,
            timeout=600,
        )
        assert result.returncode == 0, f"{script}: {result.stderr[-3000:]}"
    return root


def test_odometry_report_scores_every_bag(staged):
    report = json.loads((staged / "reports/odometry.json").read_text())
    manifest = json.loads((staged / "data/bags/rocky/manifest.json").read_text())
    ok = {s["route_id"] for s in manifest["segments"] if s["status"] == "ok"}
    bags = report["terrains"]["rocky"]["bags"]
    assert set(bags) == ok
    for metrics in bags.values():
        assert metrics["ate_rmse_m"] >= 0 and metrics["distance_m"] > 1.0
    for route in ok:
        for source in ("kiss_icp", "ground_truth"):
            assert (staged / "data/odometry/rocky" / source / f"{route}.tum").is_file()
    figure = staged / "reports/figures/odometry.png"  # one row per terrain: its longest bag and its worst
    assert figure.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    import matplotlib.image

    height, width = matplotlib.image.imread(figure).shape[:2]
    assert (width, height) == (1200, 600)  # 2 panels of 5 x 5 in at 120 dpi, one terrain


def test_kiss_icp_poses_are_also_an_odometry_bag_with_tf_beside_the_tum_file(staged):
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    from marstrav.io.bags import read_odometry
    from marstrav.odometry import read_tum

    folder = staged / "data/odometry/rocky/kiss_icp"
    routes = sorted(p.stem for p in folder.glob("*.tum"))
    assert routes and sorted(p.name for p in folder.iterdir() if p.is_dir()) == routes  # nothing partial left
    tum = read_tum(folder / f"{routes[0]}.tum")
    odom = read_odometry(folder / routes[0], "/odometry/kiss_icp")
    assert np.array_equal(odom.stamp_ns, tum.stamp_ns) and np.array_equal(odom.position, tum.position)
    assert (odom.frame_id, odom.child_frame_id) == ("odom", "base_link")
    (mcap_file,) = (folder / routes[0]).glob("*.mcap")
    with open(mcap_file, "rb") as handle:
        tf = [
            ros.transforms[0]
            for _, channel, _, ros in make_reader(handle, decoder_factories=[DecoderFactory()]).iter_decoded_messages()
            if channel.topic == "/tf"
        ]
    assert len(tf) == len(tum.stamp_ns) and {(t.header.frame_id, t.child_frame_id) for t in tf} == {
        ("odom", "base_link")
    }
    assert np.array_equal(
        [[t.transform.translation.x, t.transform.translation.y, t.transform.translation.z] for t in tf], tum.position
    )


def test_labels_are_normalised_on_training_routes_and_interpolated(staged):
    normalizer = TCNormalizer.load(staged / "data/labels/tc_normalizer.json")
    manifest = json.loads((staged / "data/bags/rocky/manifest.json").read_text())
    train_raw = []
    for seg in manifest["segments"]:
        if seg["status"] != "ok":
            continue
        folder = staged / "data/labels/rocky" / seg["route_id"]
        cells = np.genfromtxt(folder / "cells.csv", delimiter=",", names=True)
        assert np.allclose(cells["tc"], normalizer.apply(cells["tc_raw"]))
        if seg["split"] == "train":
            train_raw.append(cells["tc_raw"])
        tc_map = TCMap.load_npz(folder / "tc_map.npz")
        assert tc_map.mask.any() and np.all((tc_map.values[tc_map.mask] >= 0) & (tc_map.values[tc_map.mask] <= 1))
    lo, hi = np.percentile(np.concatenate(train_raw), [1, 99])
    assert (normalizer.lo, normalizer.hi) == pytest.approx((lo, hi))


QUALITY_KEYS = (
    "cross_drive_mae",
    "constant_mae",
    "cross_drive_r",
    "curvature_spearman",
    "oracle_mae",
    "oracle_constant_mae",
)


def test_label_quality_reports_every_figure_for_default_and_each_variant(staged):
    report = json.loads((staged / "reports/label_quality.json").read_text())
    variants = compose(["experiment=smoke"]).label_quality.variants
    for name in ("default", *variants):
        for key in QUALITY_KEYS:
            assert key in report[name], f"{name} lacks {key}"
        assert report[name]["constant_mae"] > 0 and report[name]["oracle_constant_mae"] > 0
        assert -1 <= report[name]["curvature_spearman"] <= 1
    # the smoke experiment labels on ground truth: the ground_truth variant relabels the
    # same bags with the same poses, so it must agree with the stored labels
    assert report["ground_truth"]["cross_drive_mae"] == pytest.approx(report["default"]["cross_drive_mae"])
    assert "observed_fraction" in report["default"]
    assert (staged / "reports/figures/label_quality.png").is_file()


def test_speed_invariance_is_reported_for_both_domains(staged):
    study = json.loads((staged / "reports/label_quality.json").read_text())["speed_invariance"]
    for domain in ("spatial", "time"):
        assert study["summary"][domain]["routes"] >= 1
        assert -1.0 <= study["summary"][domain]["mean_pearson_r"] <= 1.0


def test_labels_use_the_configured_poses(staged):
    report = json.loads((staged / "reports/labels.json").read_text())
    assert report["poses"] == compose(["experiment=smoke"]).odometry.source


def _labels_run(staged, out, *extra):
    args = [*_overrides(staged), f"paths.labels={out}/labels", f"paths.reports={out}/reports", *extra]
    return subprocess.run(
        [sys.executable, str(REPO_ROOT / "pipelines" / "labels.py"), *args],
        cwd=staged,
        capture_output=True,
        text=True,
        timeout=600,
    )


def test_labels_are_the_same_bytes_with_one_and_two_jobs(staged, tmp_path):
    for jobs in (1, 2):
        result = _labels_run(staged, tmp_path / f"j{jobs}", f"collect.n_jobs={jobs}")
        assert result.returncode == 0, result.stderr[-2000:]
    one, two = (
        sorted(p.relative_to(tmp_path / f"j{j}") for p in (tmp_path / f"j{j}/labels").rglob("*") if p.is_file())
        for j in (1, 2)
    )
    assert one == two and len(one) > 4
    for rel in one:
        assert (tmp_path / "j1" / rel).read_bytes() == (tmp_path / "j2" / rel).read_bytes(), rel


def test_a_broken_bag_in_a_worker_is_one_line_naming_it(staged, tmp_path):
    import shutil

    bags = tmp_path / "bags"
    shutil.copytree(staged / "data/bags", bags)
    manifest = json.loads((bags / "rocky/manifest.json").read_text())
    bag = next(s["bag"] for s in manifest["segments"] if s["status"] == "ok")
    for f in (bags / "rocky" / bag).glob("*.mcap"):
        f.write_bytes(f.read_bytes()[:200])  # cut short
    result = _labels_run(staged, tmp_path, f"paths.bags={bags}", "collect.n_jobs=2")
    assert result.returncode == 2, result.stderr[-2000:]
    lines = [
        line for line in result.stderr.replace("\r", "\n").splitlines() if line.strip() and "bag/s" not in line
    ]  # but the progress bar
    assert len(lines) == 1 and lines[0].startswith("error: ") and bag in lines[0], result.stderr[-2000:]
    assert "Traceback" not in result.stderr


def test_a_failed_odometry_run_leaves_the_previous_outputs_as_they_were(staged, tmp_path):
    import shutil

    bags, odometry = tmp_path / "bags", tmp_path / "odometry"
    shutil.copytree(staged / "data/bags", bags)
    shutil.copytree(staged / "data/odometry", odometry)
    before = {p.relative_to(odometry): p.read_bytes() for p in sorted(odometry.rglob("*")) if p.is_file()}
    manifest = json.loads((bags / "rocky/manifest.json").read_text())
    last = [s["bag"] for s in manifest["segments"] if s["status"] == "ok"][-1]  # the others finish first
    for f in (bags / "rocky" / last).glob("*.mcap"):
        f.write_bytes(f.read_bytes()[:200])
    args = [
        *_overrides(staged),
        f"paths.bags={bags}",
        f"paths.odometry={odometry}",
        f"paths.reports={tmp_path}/reports",
        "collect.n_jobs=2",
    ]
    result = subprocess.run(
        [sys.executable, str(REPO_ROOT / "pipelines" / "odometry.py"), *args],
        cwd=staged,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert result.returncode == 2, result.stderr[-2000:]
    # One error line; the workers stopped mid-bag may add multiprocessing's note on leaked semaphores.
    errors = [line for line in result.stderr.replace("\r", "\n").splitlines() if line.startswith("error: ")]
    assert len(errors) == 1 and last in errors[0] and "Traceback" not in result.stderr, result.stderr[-2000:]
    after = {p.relative_to(odometry): p.read_bytes() for p in sorted(odometry.rglob("*")) if p.is_file()}
    assert after == before
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".")] == []  # no staging folder left
    assert not (tmp_path / "reports" / "odometry.json").exists()


def test_a_closed_loop_drive_with_the_constant_source_reaches_its_goal_and_records_its_bag(staged, tmp_path):
    """Issue #15, acceptance 2: one short pair on the smoke terrain, constant costmap."""
    import csv

    from omegaconf import OmegaConf

    from marstrav.cli import main as cli_main
    from marstrav.config_types import to_typed
    from marstrav.configs.labels import LabelsConfig
    from marstrav.io.bags import bag_topics, read_imu
    from marstrav.navigate.bag import COSTMAP_TOPIC, PLAN_TOPIC
    from marstrav.navigate.drive import drive_pair
    from marstrav.navigate.realised import realised_cost
    from marstrav.navigate.sources import ConstantSource
    from marstrav.navigate.stage import _world, drive_setup, stage_pairs

    cfg = compose(overrides=_overrides(staged))
    setup = drive_setup(cfg)
    pair = stage_pairs(cfg, setup.navigate)[0]
    assert pair.terrain == "rocky" and 4.0 <= pair.straight_line_m <= 6.0
    world, rover, sensors = _world(OmegaConf.to_container(cfg, resolve=True), pair.terrain)
    bag = tmp_path / "drive"
    outcome = drive_pair(world, rover, sensors, pair, ConstantSource(setup.grid, 0.3), setup, 0, bag)

    assert outcome.success, outcome.reason
    end = outcome.path_xy_m[-1]
    assert np.hypot(end[0] - pair.goal_xy_m[0], end[1] - pair.goal_xy_m[1]) <= setup.navigate.goal_tolerance_m
    # the shortest path on free ground: at most a little longer than the straight line
    assert pair.straight_line_m - 0.5 <= outcome.path_length_m <= 1.3 * pair.straight_line_m
    topics = bag_topics(bag)
    assert topics[COSTMAP_TOPIC] == ("nav_msgs/msg/OccupancyGrid", outcome.n_replans)
    assert topics[PLAN_TOPIC] == ("nav_msgs/msg/Path", outcome.n_replans)
    # 2 Hz replanning from the first frame (0.1-0.3 s in) to the end
    assert abs(outcome.n_replans - outcome.time_s * setup.navigate.replan_hz) <= 2
    imu = read_imu(bag, setup.topics.imu)
    assert abs(len(imu.stamp_ns) - 200.0 * outcome.time_s) <= 2  # 200 Hz for the whole drive

    normaliser = staged / "data/labels/tc_normalizer.json"
    from marstrav.labels.normalize import TCNormalizer

    cost = realised_cost(
        bag,
        setup.topics,
        to_typed(cfg.labels, LabelsConfig, "labels"),
        setup.odometry,
        TCNormalizer.load(normaliser),
        float(cfg.labels.pose_smoothing.bandwidth_s),
    )
    # recomputed by the user-facing command from the bag alone (ground-truth poses, as smoke labels use)
    out = tmp_path / "labels"
    code = cli_main(
        [
            "label",
            str(bag),
            "--out",
            str(out),
            "--poses",
            "odom",
            "--normalizer",
            str(normaliser),
            "--config-override",
            "experiment=smoke",
        ]
    )
    assert code in (0, None)
    with open(out / "tc_cells.csv") as handle:
        tc = [float(row["tc"]) for row in csv.DictReader(handle)]
    assert cost.n_cells == len(tc) > 10
    assert cost.mean_tc == pytest.approx(float(np.mean(tc)), abs=1e-6)
