"""Speed invariance: one route at 0.3 and 0.9 m/s, spatial- vs time-domain TC per cell.

The synthetic route is 6 m along +x; its IMU response is a fixed function of position
(what the paper's spatial-domain argument assumes): a slow load on a_z and a roll rate
that rise and fall every 2 m, and a 5 cm-wavelength vibration on a_x whose envelope
varies every 1.3 m, so the jerk and the other two terms vary independently from cell to
cell. At constant speed v the time-domain terms are v x the spatial jerk and the same
angular mean, so the time-domain TC mixes the terms differently at each speed while the
spatial one sees the same signal per metre at both.
"""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest

from marstrav.io.bags import BagWriter, PoseSeries, Topics
from marstrav.labels.from_bag import imu_on_trajectory
from marstrav.labels.speed_invariance import (
    Drive,
    labels_by_domain,
    pearson_r,
    shared_cell_tc,
    speed_invariance,
)
from marstrav.labels.tc import CellCosts, SampleCounts
from marstrav.testing.config import typed_config

S = 1_000_000_000
T0_NS = 500 * S
ROUTE_M, X0_M, IMU_RATE_HZ = 6.0, 0.01, 100.0
MARS_G = 3.72076
TOPICS = Topics(imu="/test/imu")


def imu_response(x_m):
    """Specific force and rate as a function of position only (amplitudes in m/s^2, rad/s)."""
    slow = 0.5 * (1.0 + np.sin(2.0 * np.pi * x_m / 2.0))
    envelope = 0.015 * (1.0 + np.cos(2.0 * np.pi * x_m / 1.3))
    zero = np.zeros_like(x_m)
    accel = np.column_stack([envelope * np.sin(2.0 * np.pi * x_m / 0.05), zero, MARS_G + 1.0 * slow])
    gyro = np.column_stack([0.2 * slow, zero, zero])
    return accel, gyro


def drive_route(tmp_path, speed_mps) -> Drive:
    t_imu = np.arange(0.0, ROUTE_M / speed_mps, 1.0 / IMU_RATE_HZ)
    accel, gyro = imu_response(X0_M + speed_mps * t_imu)
    bag = tmp_path / f"route_{speed_mps}"
    with BagWriter(bag) as writer:
        writer.write_imu_batch(TOPICS.imu, T0_NS + np.round(t_imu * S).astype(np.int64), "imu", accel, gyro)
    # Ground truth at 50 Hz, a little longer than the IMU record.
    t_pose = np.arange(-0.1, ROUTE_M / speed_mps + 0.1, 0.02)
    x = X0_M + speed_mps * t_pose
    positions = np.column_stack([x, np.full_like(x, 0.1), np.zeros_like(x)])
    quats = np.tile([0.0, 0.0, 0.0, 1.0], (len(t_pose), 1))
    poses = PoseSeries(T0_NS + np.round(t_pose * S).astype(np.int64), positions, quats, "odom", "base_link")
    return Drive(speed_mps, bag, poses)


@pytest.fixture(scope="module")
def drives(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("speeds")
    return [drive_route(tmp, 0.3), drive_route(tmp, 0.9)]


def test_spatial_domain_tc_is_speed_invariant_and_time_domain_is_not(drives):
    report = speed_invariance(drives, TOPICS, typed_config("labels"))
    spatial, time = report["spatial"]["pairs"][0], report["time"]["pairs"][0]
    assert spatial["speeds_mps"] == [0.3, 0.9] and spatial["n_cells"] == time["n_cells"] == 30
    assert spatial["pearson_r"] > 0.95
    assert time["pearson_r"] < spatial["pearson_r"] - 0.1
    assert report["spatial"]["mean_pearson_r"] == spatial["pearson_r"]
    assert [d["n_imu_samples"] for d in report["drives"]] == [2000, 667]  # 100 Hz for 20 s, 6.67 s
    assert all(d["n_nonfinite"] == d["n_out_of_order"] == d["n_outside_pose_span"] == 0 for d in report["drives"])
    json.dumps(report)  # what the labels stage writes


def test_time_domain_correlation_is_the_spatial_terms_with_jerk_times_speed(drives):
    # At constant speed: angular time mean = theta_cum, da/dt = v da/ds. So the time-domain
    # TC per cell is accel_rms + theta + v * spatial jerk, computed here from the spatial cells.
    rebuilt = {}
    for drive in drives:
        samples = imu_on_trajectory(drive.bag, TOPICS, typed_config("labels"), drive.poses)
        labels = labels_by_domain(samples, typed_config("labels"))
        c = labels["spatial"].cells
        rebuilt[drive.speed_mps] = dataclasses.replace(
            c, tc_raw=c.accel_rms_mps2 + c.angular_radps + drive.speed_mps * c.jerk_rms
        )
        np.testing.assert_allclose(labels["time"].cells.tc_raw, rebuilt[drive.speed_mps].tc_raw, rtol=1e-6)
    report = speed_invariance(drives, TOPICS, typed_config("labels"))
    expected = pearson_r(*shared_cell_tc(rebuilt[0.3], rebuilt[0.9]))
    assert report["time"]["pairs"][0]["pearson_r"] == pytest.approx(expected, abs=1e-9)


def test_pearson_r_against_hand_numbers():
    # dx = (-1, 0, 1), dy = (-7/3, -1/3, 8/3): sum dx dy = 5, |dx|^2 = 2, |dy|^2 = 114/9.
    assert pearson_r([1, 2, 3], [2, 4, 7]) == pytest.approx(5.0 / math.sqrt(2.0 * 114.0 / 9.0), rel=1e-12)
    assert math.isnan(pearson_r([1, 2], [3, 5]))  # two cells always line up
    assert math.isnan(pearson_r([1, 2, 3], [4, 4, 4]))


def _cells(ix, iy, tc) -> CellCosts:
    n = len(tc)
    ones = np.ones(n)
    return CellCosts(
        ix=np.array(ix),
        iy=np.array(iy),
        x_m=ones,
        y_m=ones,
        tc_raw=np.array(tc, float),
        accel_rms_mps2=ones,
        angular_radps=ones,
        jerk_rms=ones,
        n_samples=np.full(n, 4),
        n_pairs=np.full(n, 3),
        counts=SampleCounts(4 * n, 0, 0, 0, 0, 0, 4 * n),
        cell_size_m=0.2,
        domain="spatial",
    )


def test_only_cells_both_drives_labelled_are_compared_and_matched_by_ix_iy():
    a = _cells([0, 0, 1, 2], [0, 1, 0, 0], [1.0, 2.0, 3.0, 4.0])
    b = _cells([0, 1, 2, 5], [1, 0, 0, 0], [20.0, 30.0, 40.0, 99.0])
    tc_a, tc_b = shared_cell_tc(a, b)
    assert tc_a.tolist() == [2.0, 3.0, 4.0] and tc_b.tolist() == [20.0, 30.0, 40.0]


def test_one_speed_is_not_a_comparison(drives):
    with pytest.raises(ValueError, match="distinct speeds"):
        speed_invariance([drives[0], drives[0]], TOPICS, typed_config("labels"))
