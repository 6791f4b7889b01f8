"""`marstrav label` on bags the simulator did not write: hand-worked TC, bad inputs.

The rover drives along +x at 0.5 m/s through three 0.2 m cells, IMU at 10 Hz, so every
sample is 0.05 m from the last and each cell holds 4 samples (x = 0.025 + 0.05 k):

    cell 0 (ix 0, centre x 0.1): samples 0-3   a = (0, 0, 3)        w = (0, 0, 0.2)
    cell 1 (ix 1, centre x 0.3): samples 4-7   a = (0, 0, 4|2|4|2)  w = (0.3, 0.4, 0)
    cell 2 (ix 2, centre x 0.5): samples 8-11  a = (3, 0, 4)        w = (0, 0, 1|0|1|0)

y = 0.25 throughout (iy 1, centre y 0.3). Worked by hand (paper, Data Production, w = 1;
differences only between consecutive samples inside one cell, Delta s = 0.05 m):

    cell 0: RMS|a| = 3; theta_cum = 0.2; jerk 0                       TC = 3.2
    cell 1: RMS|a| = sqrt((16+4+16+4)/4) = sqrt(10); theta = |(0.3,0.4,0)| = 0.5;
            each of the 3 pairs has |Delta a| = 2, j = 2 / 0.05 = 40, RMS 40
                                                                      TC = sqrt(10) + 40.5
    cell 2: RMS|a| = |(3,0,4)| = 5; jerk 0; theta = (1 + 0 + 1) 0.05 / (3 * 0.05) = 2/3
            (the angular term weights the first sample of each pair)  TC = 5 + 2/3
"""

from __future__ import annotations

import csv
import json
import math
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from rosbags.rosbag2 import StoragePlugin, Writer

from marstrav.cli import main
from marstrav.io import messages
from marstrav.io.bags import TYPESTORE, BagWriter

S = 1_000_000_000
T0_NS = 1_700_000_000 * S  # a real-looking epoch stamp
IMU_TOPIC, ODOM_TOPIC = "/rover/imu", "/rover/odom"
SPEED_MPS, IMU_DT_NS, X0_M, Y_M = 0.5, 100_000_000, 0.025, 0.25

EXPECTED_TC_RAW = [3.2, math.sqrt(10.0) + 40.5, 5.0 + 2.0 / 3.0]
EXPECTED_X_M = [0.1, 0.3, 0.5]
EXPECTED_Y_M = 0.3


def _imu_signals():
    accel = np.zeros((12, 3))
    gyro = np.zeros((12, 3))
    accel[0:4] = (0.0, 0.0, 3.0)
    gyro[0:4] = (0.0, 0.0, 0.2)
    accel[4:8, 2] = (4.0, 2.0, 4.0, 2.0)
    gyro[4:8] = (0.3, 0.4, 0.0)
    accel[8:12] = (3.0, 0.0, 4.0)
    gyro[8:12, 2] = (1.0, 0.0, 1.0, 0.0)
    stamps = T0_NS + IMU_DT_NS * np.arange(12, dtype=np.int64)
    return stamps, accel, gyro


def _odometry(moving=True):
    """Ground truth every 43 ms from before the first IMU sample to after the last.

    Off the IMU clock, so the positions at IMU stamps have to be interpolated.
    """
    stamps = T0_NS + 13_000_000 + 43_000_000 * np.arange(-3, 29, dtype=np.int64)
    t_s = (stamps - T0_NS) / S
    x = X0_M + SPEED_MPS * t_s if moving else np.full(len(t_s), X0_M)
    return stamps, np.column_stack([x, np.full(len(x), Y_M), np.zeros(len(x))])


def _write_odometry(bag, moving=True, nan_poses=(), missing_poses=()):
    for k, (stamp, position) in enumerate(zip(*_odometry(moving))):
        if k in missing_poses:
            continue
        position = np.full(3, np.nan) if k in nan_poses else position
        bag.write_odometry(ODOM_TOPIC, int(stamp), "world", "rover_base", position, (0.0, 0.0, 0.0, 1.0))


def write_route_bag(path, with_imu=True, moving=True, nan_poses=(), missing_poses=(), extra_imu=()):
    """extra_imu: (stamp offset after sample k in ns, k, accel, gyro) samples added in time order."""
    with BagWriter(path) as bag:
        bag.write_tf_static([("rover_base", "rover_imu", (0.1, 0.0, 0.2), (0.0, 0.0, 0.0, 1.0))])
        if with_imu:
            stamps, accel, gyro = _imu_signals()
            for offset_ns, k, a, w in extra_imu:
                stamps = np.append(stamps, stamps[k] + offset_ns)
                accel, gyro = np.vstack([accel, a]), np.vstack([gyro, w])
            order = np.argsort(stamps, kind="stable")
            bag.write_imu_batch(IMU_TOPIC, stamps[order], "rover_imu", accel[order], gyro[order])
        _write_odometry(bag, moving, nan_poses, missing_poses)
    return path


def write_dirty_route_bag(path):
    """The same drive plus 2 non-finite and 2 out-of-order IMU samples.

    Written with rosbags directly, log time = arrival order: BagWriter logs at the header
    stamp and so would sort out-of-order stamps back into place.
    """
    stamps, accel, gyro = _imu_signals()
    rows = [(int(t), a, w) for t, a, w in zip(stamps, accel, gyro)]
    nan3 = (np.nan, 0.0, 0.0)
    extra = {  # inserted after sample k; wild values would change the TC if they were used
        2: (int(stamps[2]) + 50_000_000, nan3, (0.0, 0.0, 0.0)),  # NaN acceleration
        5: (int(stamps[5]) - 30_000_000, (0.0, 0.0, 99.0), (9.0, 9.0, 9.0)),  # earlier than sample 5
        9: (int(stamps[9]), (50.0, 0.0, 0.0), (0.0, 0.0, 0.0)),  # repeats sample 9's stamp
        10: (int(stamps[10]) + 50_000_000, (0.0, 0.0, 3.0), nan3),  # NaN rate
    }
    dirty = []
    for k, row in enumerate(rows):
        dirty.append(row)
        if k in extra:
            dirty.append(extra[k])
    odom_stamps, positions = _odometry()
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        imu_c = writer.add_connection(IMU_TOPIC, messages.IMU, typestore=TYPESTORE)
        odom_c = writer.add_connection(ODOM_TOPIC, messages.ODOMETRY, typestore=TYPESTORE)
        for stamp, position in zip(odom_stamps, positions):
            msg = messages.odometry_msg(int(stamp), "world", "rover_base", position, (0, 0, 0, 1), (0, 0, 0), (0, 0, 0))
            writer.write(odom_c, int(stamp), TYPESTORE.serialize_cdr(msg, messages.ODOMETRY))
        for k, (stamp, a, w) in enumerate(dirty):
            msg = messages.imu_msg(stamp, "rover_imu", a, w)
            writer.write(imu_c, T0_NS + k * 1_000_000, TYPESTORE.serialize_cdr(msg, messages.IMU))
    return path


def write_normalizer(path, lo=3.0, hi=43.0):
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps({"lo": lo, "hi": hi, "percentiles": [1.0, 99.0]}))
    return path


def label(bag, out, *extra, normalizer=None):
    # Linear positions between the poses: the hand-worked cells assume them.
    argv = [
        "label",
        str(bag),
        "--out",
        str(out),
        "--imu-topic",
        IMU_TOPIC,
        "--odom-topic",
        ODOM_TOPIC,
        "--poses",
        "odom",
        "--config-override",
        "labels.pose_smoothing.bandwidth_s=0",
    ]
    if normalizer is not None:
        argv += ["--normalizer", str(normalizer)]
    return main(argv + list(extra))


def read_cells(out):
    with open(out / "tc_cells.csv", newline="") as f:
        reader = csv.DictReader(f)
        assert reader.fieldnames == ["x", "y", "tc_raw", "tc", "n_samples"]
        return list(reader)


def one_line_error(capsys):
    err = capsys.readouterr().err.strip().splitlines()
    errors = [line for line in err if line.startswith("error: ")]
    assert len(errors) == 1, err
    return errors[0]


# ---- a user's bag, worked by hand --------------------------------------------------


def test_tc_raw_matches_the_hand_worked_cells(tmp_path):
    bag = write_route_bag(tmp_path / "user_bag")
    out = tmp_path / "out"
    assert label(bag, out, normalizer=write_normalizer(tmp_path / "norm.json")) == 0
    cells = read_cells(out)
    assert [float(c["tc_raw"]) for c in cells] == pytest.approx(EXPECTED_TC_RAW, rel=1e-9)
    assert [int(c["n_samples"]) for c in cells] == [4, 4, 4]
    assert [float(c["x"]) for c in cells] == pytest.approx(EXPECTED_X_M, abs=1e-9)
    assert [float(c["y"]) for c in cells] == pytest.approx([EXPECTED_Y_M] * 3, abs=1e-9)
    # The stored normaliser lo 3, hi 43: (TC - 3) / 40, clipped.
    expected_tc = [0.2 / 40, 1.0, (2.0 + 2.0 / 3.0) / 40]
    assert [float(c["tc"]) for c in cells] == pytest.approx(expected_tc, rel=1e-9)
    png = out / "tc_map.png"
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 5_000
    report = json.loads((out / "label_report.json").read_text())
    assert report["report"]["n_samples_used"] == 12 and report["normalizer"]["lo"] == 3.0


def test_without_a_stored_normaliser_it_fits_on_the_bag_and_warns(tmp_path, capsys):
    bag = write_route_bag(tmp_path / "user_bag")
    out = tmp_path / "out"
    assert label(bag, out, "--config-override", f"paths.labels={tmp_path / 'no_data' / 'labels'}") == 0
    assert "warning: no stored TC normaliser" in capsys.readouterr().err
    tc = np.array([float(c["tc"]) for c in read_cells(out)])
    assert tc.min() == 0.0 and tc.max() == 1.0
    # Fitted on these cells' 1st/99th percentiles: the middle cell sits strictly inside.
    raw = np.array(EXPECTED_TC_RAW)
    lo, hi = np.percentile(raw, [1.0, 99.0])
    assert tc == pytest.approx(np.clip((raw - lo) / (hi - lo), 0, 1), rel=1e-9)


def test_the_stored_pipeline_normaliser_is_the_default(tmp_path, capsys):
    bag = write_route_bag(tmp_path / "user_bag")
    write_normalizer(tmp_path / "data" / "labels" / "tc_normalizer.json", lo=0.0, hi=100.0)
    out = tmp_path / "out"
    assert label(bag, out, "--config-override", f"paths.labels={tmp_path / 'data' / 'labels'}") == 0
    assert "warning" not in capsys.readouterr().err
    assert [float(c["tc"]) for c in read_cells(out)] == pytest.approx([t / 100 for t in EXPECTED_TC_RAW], rel=1e-9)


def test_config_overrides_reach_the_tc_formula(tmp_path):
    bag = write_route_bag(tmp_path / "user_bag")
    out = tmp_path / "out"
    norm = write_normalizer(tmp_path / "norm.json")
    # w3 = 0 removes the jerk term: cell 1 becomes sqrt(10) + 0.5.
    assert label(bag, out, "--config-override", "labels.weights.w3=0", normalizer=norm) == 0
    assert float(read_cells(out)[1]["tc_raw"]) == pytest.approx(math.sqrt(10.0) + 0.5, rel=1e-9)


# ---- bad inputs ----------------------------------------------------------------------


def test_nan_and_out_of_order_samples_are_counted_and_skipped(tmp_path, capsys):
    norm = write_normalizer(tmp_path / "norm.json")
    clean, dirty = tmp_path / "clean_out", tmp_path / "dirty_out"
    assert label(write_route_bag(tmp_path / "clean"), clean, normalizer=norm) == 0
    capsys.readouterr()
    assert label(write_dirty_route_bag(tmp_path / "dirty"), dirty, normalizer=norm) == 0
    printed = capsys.readouterr().out
    assert "nonfinite 2" in printed and "out of order 2" in printed
    assert (dirty / "tc_cells.csv").read_text() == (clean / "tc_cells.csv").read_text()
    report = json.loads((dirty / "label_report.json").read_text())["report"]
    assert (report["n_imu_samples"], report["n_nonfinite"], report["n_out_of_order"]) == (16, 2, 2)
    assert report["n_samples_used"] == 12


def test_impossible_imu_readings_are_counted_and_left_out(tmp_path, capsys):
    # A finite 1e300 (which made tc_raw inf) and a flipped exponent bit (3.5 -> 230,471 m/s^2),
    # 50 ms after samples 2 and 6: used, they would change cells 0 and 1.
    extra = [
        (50_000_000, 2, (1e300, 0.0, 0.0), (0.0, 0.0, 0.0)),
        (50_000_000, 6, (0.0, 0.0, 230_471.0), (0.0, 0.0, 0.0)),
        (70_000_000, 6, (0.0, 0.0, 3.0), (0.0, 40.0, 0.0)),
    ]  # 40 rad/s: beyond 2000 deg/s
    norm = write_normalizer(tmp_path / "norm.json")
    out = tmp_path / "out"
    assert label(write_route_bag(tmp_path / "spiky", extra_imu=extra), out, normalizer=norm) == 0
    assert "implausible 3" in capsys.readouterr().out
    assert [float(c["tc_raw"]) for c in read_cells(out)] == pytest.approx(EXPECTED_TC_RAW, rel=1e-9)
    report = json.loads((out / "label_report.json").read_text())["report"]
    assert (report["n_imu_samples"], report["n_implausible"], report["n_samples_used"]) == (15, 3, 12)


def test_with_the_limits_off_the_impossible_reading_reaches_the_label(tmp_path):
    extra = [(50_000_000, 2, (1e300, 0.0, 0.0), (0.0, 0.0, 0.0))]
    out = tmp_path / "out"
    assert (
        label(
            write_route_bag(tmp_path / "spiky", extra_imu=extra),
            out,
            "--config-override",
            "labels.max_abs_accel_mps2=null",
            normalizer=write_normalizer(tmp_path / "norm.json"),
        )
        == 0
    )
    assert float(read_cells(out)[0]["tc_raw"]) > 1e300


def test_imu_samples_in_a_long_odometry_gap_get_no_label(tmp_path, caplog):
    # The poses at 0.185-0.658 s missing: those at 0.142 and 0.701 s are 0.559 s apart,
    # longer than max_pose_gap_s 0.5. IMU samples 2-7 (0.2-0.7 s) lie inside; cell 1
    # (samples 4-7) is gone, cell 0 keeps samples 0-1 (one pair: TC 3.2 as before) and
    # cell 2 all of 8-11 (5 + 2/3 as before).
    bag = write_route_bag(tmp_path / "gappy", missing_poses=range(7, 19))
    norm = write_normalizer(tmp_path / "norm.json")
    out = tmp_path / "out"
    assert label(bag, out, normalizer=norm) == 0
    assert (
        f"{bag}: 1 odometry gaps longer than 0.50 s (longest 0.56 s); 6 IMU samples in them get no label" in caplog.text
    )
    cells = read_cells(out)
    assert [float(c["x"]) for c in cells] == pytest.approx([0.1, 0.5])
    assert [float(c["tc_raw"]) for c in cells] == pytest.approx([3.2, 5.0 + 2.0 / 3.0], rel=1e-9)
    assert [int(c["n_samples"]) for c in cells] == [2, 4]
    report = json.loads((out / "label_report.json").read_text())["report"]
    assert (report["n_in_pose_gaps"], report["n_pose_gaps"]) == (6, 1)
    assert report["longest_pose_gap_s"] == pytest.approx(0.559, abs=1e-9)
    # Without the limit the straight line across the gap fills cell 1 in (here it is
    # right: the rover did drive straight at constant speed).
    bridged = tmp_path / "bridged"
    assert label(bag, bridged, "--config-override", "labels.max_pose_gap_s=null", normalizer=norm) == 0
    assert [float(c["tc_raw"]) for c in read_cells(bridged)] == pytest.approx(EXPECTED_TC_RAW, rel=1e-9)


@pytest.mark.parametrize(
    ("override", "expected"),
    [
        ("labels.diff_across_cells=nope", "labels.diff_across_cells: Value 'nope' is not a valid bool (type str)"),
        ("labels.include_gravity=maybe", "labels.include_gravity: Value 'maybe' is not a valid bool (type str)"),
        ("labels.cell_size_m=abc", "labels.cell_size_m: Value 'abc' of type 'str' could not be converted to Float"),
        ("labels.weights.w2=heavy", "labels.weights.w2: Value 'heavy' of type 'str' could not be converted to Float"),
        ("+labels.bgk.radus_m=1", "labels.bgk.radus_m: Key 'radus_m' not in 'BGKConfig'"),
        ("labels.max_pose_gap_s=-1", "labels.max_pose_gap_s: must be > 0 or null, got -1.0"),
    ],
)
def test_a_config_value_of_the_wrong_type_is_a_one_line_error_naming_the_key(tmp_path, capsys, override, expected):
    out = tmp_path / "out"
    assert label(write_route_bag(tmp_path / "user_bag"), out, "--config-override", override) == 2
    assert one_line_error(capsys) == f"error: --config-override: {expected}"
    _assert_nothing_written(out)


def _assert_nothing_written(out):
    assert not out.exists() or list(out.iterdir()) == []


def test_non_finite_odometry_poses_are_skipped_and_the_map_still_drawn(tmp_path):
    # poses 0-2 lie before the first IMU sample, 30-31 after the last: NaN there changes no cell
    bag = write_route_bag(tmp_path / "user_bag", nan_poses=(0, 1, 30, 31))
    out = tmp_path / "out"
    assert label(bag, out, normalizer=write_normalizer(tmp_path / "norm.json")) == 0
    assert [float(c["tc_raw"]) for c in read_cells(out)] == pytest.approx(EXPECTED_TC_RAW, rel=1e-9)
    assert (out / "tc_map.png").stat().st_size > 5_000
    assert json.loads((out / "label_report.json").read_text())["report"]["n_poses_dropped"] == 4


def test_a_bag_without_the_imu_topic_names_the_bag_and_its_topics(tmp_path, capsys):
    bag = write_route_bag(tmp_path / "no_imu", with_imu=False)
    out = tmp_path / "out"
    assert label(bag, out) == 2
    assert one_line_error(capsys) == f"error: {bag}: no topic {IMU_TOPIC} (topics: {ODOM_TOPIC}, /tf_static)"
    _assert_nothing_written(out)


def test_a_rover_that_never_moved_is_a_one_line_error(tmp_path, capsys):
    bag = write_route_bag(tmp_path / "parked", moving=False)
    out = tmp_path / "out"
    assert label(bag, out) == 2
    line = one_line_error(capsys)
    assert line.startswith(f"error: {bag}: rover never moved (0.000 m travelled")
    _assert_nothing_written(out)


def test_a_truncated_bag_is_a_one_line_error(tmp_path, capsys):
    bag = write_route_bag(tmp_path / "cut")
    mcap = bag / "cut.mcap"
    mcap.write_bytes(mcap.read_bytes()[: mcap.stat().st_size // 2])
    out = tmp_path / "out"
    assert label(bag, out) == 2
    assert one_line_error(capsys).startswith(f"error: {bag}: cannot open bag")
    _assert_nothing_written(out)


def test_a_config_typo_is_a_one_line_error(tmp_path, capsys):
    bag = write_route_bag(tmp_path / "user_bag")
    out = tmp_path / "out"
    assert label(bag, out, "--config-override", "labels.eps_mm=0.1") == 2
    assert one_line_error(capsys) == "error: --config-override: labels.eps_mm: Key 'eps_mm' not in 'LabelsConfig'"
    _assert_nothing_written(out)


def test_kiss_icp_poses_without_the_odometry_module_say_what_to_do(tmp_path, capsys, monkeypatch):
    monkeypatch.setitem(sys.modules, "marstrav.odometry", None)  # import fails, as before it exists
    bag = write_route_bag(tmp_path / "user_bag")
    out = tmp_path / "out"
    assert main(["label", str(bag), "--out", str(out), "--poses", "kiss_icp"]) == 2
    line = one_line_error(capsys)
    assert line.startswith("error: --poses kiss_icp: KISS-ICP odometry is not available") and "--poses odom" in line
    _assert_nothing_written(out)


def test_a_failing_writer_leaves_no_output(tmp_path, monkeypatch):
    import marstrav.labels.maps as maps

    def broken_png(*args, **kwargs):
        raise RuntimeError("disk full")

    monkeypatch.setattr(maps, "save_label_map_png", broken_png)
    out = tmp_path / "out"
    with pytest.raises(RuntimeError):
        label(write_route_bag(tmp_path / "user_bag"), out, normalizer=write_normalizer(tmp_path / "n.json"))
    _assert_nothing_written(out)


def test_the_command_line_help_lists_the_label_options(capsys):
    with pytest.raises(SystemExit) as exit_:
        main(["label", "--help"])
    assert exit_.value.code == 0
    text = capsys.readouterr().out
    for option in (
        "--out",
        "--imu-topic",
        "--lidar-topic",
        "--odom-topic",
        "--poses",
        "--normalizer",
        "--config-override",
    ):
        assert option in text


def test_a_bag_copied_as_its_mcap_file_is_accepted(tmp_path):
    bag = write_route_bag(tmp_path / "user_bag")
    out = tmp_path / "out"
    assert label(bag / "user_bag.mcap", out, normalizer=write_normalizer(tmp_path / "n.json")) == 0
    assert len(read_cells(out)) == 3


# ---- a regular install (not editable) ------------------------------------------------


def test_a_regular_install_labels_a_bag_with_its_packaged_configs(tmp_path):
    """`pip install --target DIR .` carries conf/ inside the package; `label` works from there."""
    repo, source = Path(__file__).resolve().parents[1], tmp_path / "source"  # built from a copy: no build/ here
    skip = shutil.ignore_patterns("__pycache__", "*.egg-info")
    shutil.copytree(repo / "src", source / "src", symlinks=True, ignore=skip)
    shutil.copytree(repo / "conf", source / "conf")
    for name in ("pyproject.toml", "README.md"):
        shutil.copy(repo / name, source / name)
    target = tmp_path / "site"
    subprocess.run(
        [
            sys.executable,
            "-m",
            "pip",
            "install",
            "-q",
            "--no-deps",
            "--no-build-isolation",
            "--target",
            str(target),
            str(source),
        ],
        check=True,
        capture_output=True,
        timeout=600,
    )
    conf = target / "marstrav" / "conf"
    assert (conf / "config.yaml").is_file() and not conf.is_symlink()
    assert (conf / "image_encoder" / "dinov2_s14_pkg.yaml").is_file()  # nested groups too
    bag = write_route_bag(tmp_path / "user_bag")
    norm = write_normalizer(tmp_path / "norm.json")
    script = (
        "import sys, marstrav; from marstrav.cli import main; "
        "assert marstrav.__file__.startswith(sys.argv[1]), marstrav.__file__; sys.exit(main(sys.argv[2:]))"
    )
    argv = [
        "label",
        str(bag),
        "--out",
        str(tmp_path / "out"),
        "--imu-topic",
        IMU_TOPIC,
        "--odom-topic",
        ODOM_TOPIC,
        "--poses",
        "odom",
        "--normalizer",
        str(norm),
        "--config-override",
        "labels.pose_smoothing.bandwidth_s=0",
    ]
    done = subprocess.run(
        [sys.executable, "-c", script, str(target), *argv],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=600,
        env={**os.environ, "PYTHONPATH": str(target)},
    )
    assert done.returncode == 0, done.stderr[-2000:]
    assert [float(c["tc_raw"]) for c in read_cells(tmp_path / "out")] == pytest.approx(EXPECTED_TC_RAW, rel=1e-9)


def test_a_directory_in_the_way_of_one_output_leaves_the_others_as_they_were(tmp_path, capsys):
    out = tmp_path / "out"
    bag, norm = write_route_bag(tmp_path / "user_bag"), write_normalizer(tmp_path / "n.json")
    assert label(bag, out, normalizer=norm) == 0
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    (out / "tc_map.png").unlink()
    (out / "tc_map.png").mkdir()  # a rename onto it cannot succeed
    assert label(bag, out, "--config-override", "labels.weights.w3=0", normalizer=norm) == 2
    assert (
        one_line_error(capsys)
        == f"error: {out / 'tc_map.png'}: is a directory, so the output of that name cannot be written"
    )
    after = sorted(p.name for p in out.iterdir())
    assert after == ["label_report.json", "tc_cells.csv", "tc_map.png"]  # no temporary or backup files
    assert (out / "tc_cells.csv").read_bytes() == before["tc_cells.csv"]  # the old run's, not the new one's
    assert (out / "label_report.json").read_bytes() == before["label_report.json"]


def test_a_rename_that_fails_midway_puts_the_previous_outputs_back(tmp_path, monkeypatch):

    out = tmp_path / "out"
    bag, norm = write_route_bag(tmp_path / "user_bag"), write_normalizer(tmp_path / "n.json")
    assert label(bag, out, normalizer=norm) == 0
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    real_replace, calls = os.replace, []

    def third_placement_fails(src, dst):
        calls.append(Path(src).name)
        if Path(dst).parent == out and Path(src).name.startswith(".label_report.json.tmp"):
            raise OSError(28, "No space left on device")
        return real_replace(src, dst)

    monkeypatch.setattr(os, "replace", third_placement_fails)
    assert label(bag, out, "--config-override", "labels.weights.w3=0", normalizer=norm) == 2
    monkeypatch.setattr(os, "replace", real_replace)
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before
    assert any(c.startswith(".tc_cells.csv.tmp") for c in calls)  # it got as far as placing the first file
