"""The paper's TC formula (Data Production) against numbers worked by hand."""

import numpy as np
import pytest

from marstrav.config_types import to_typed
from marstrav.configs.labels import LabelsConfig
from marstrav.errors import ConfigError
from marstrav.labels.tc import (
    acceleration_rms,
    angular_change_per_distance,
    cell_costs,
    gravity_in_imu_frame,
    mean_angular_rate,
    spatial_jerk_rms,
    temporal_jerk_rms,
    traversability_cost,
)
from marstrav.testing.config import typed_config

TC = typed_config("labels")  # conf/labels: the paper's settings

# Three samples, all in cell (0, 0) (x, y in [0, 0.2)):
#   p0 = (0.01, 0.01, 0.00)
#   p1 = (0.04, 0.05, 0.00)   Delta p0 = (0.03, 0.04, 0)    -> ds0 = 0.05
#   p2 = (0.04, 0.11, 0.08)   Delta p1 = (0, 0.06, 0.08)    -> ds1 = 0.10
#   a0 = (0, 0, 3)  |a0|^2 = 9
#   a1 = (0, 4, 3)  |a1|^2 = 25   Delta a0 = (0, 4, 0)  |.| = 4
#   a2 = (0, 4, 0)  |a2|^2 = 16   Delta a1 = (0, 0, -3) |.| = 3
#   w0 = (0.3, 0, 0.4) |w0| = 0.5;  w1 = (0, 0.6, 0.8) |w1| = 1;  w2 unused (last sample)
#   t = (0, 0.2, 0.3)  dt0 = 0.2, dt1 = 0.1
P = np.array([[0.01, 0.01, 0.0], [0.04, 0.05, 0.0], [0.04, 0.11, 0.08]])
A = np.array([[0.0, 0, 3], [0, 4, 3], [0, 4, 0]])
W = np.array([[0.3, 0, 0.4], [0, 0.6, 0.8], [2.0, 0, 0]])
T = np.array([0.0, 0.2, 0.3])
# RMS(|a|) = sqrt((9 + 25 + 16) / 3) = sqrt(50 / 3) = 4.08248
ACC_RMS = np.sqrt(50 / 3)
# j0 = 4 / 0.05 = 80, j1 = 3 / 0.10 = 30; RMS = sqrt((6400 + 900) / 2) = sqrt(3650) = 60.41523
JERK_RMS = np.sqrt(3650)
# theta_cum = (0.5 * 0.05 + 1 * 0.10) / (0.05 + 0.10) = 0.125 / 0.15 = 5 / 6
THETA = 5 / 6
# Time domain: j = 4 / 0.2 = 20, 3 / 0.1 = 30 -> sqrt((400 + 900) / 2) = sqrt(650);
# time-mean rate = (0.5 * 0.2 + 1 * 0.1) / 0.3 = 2 / 3
JERK_RMS_T = np.sqrt(650)
THETA_T = 2 / 3


def test_terms_by_hand():
    assert acceleration_rms(A)[0] == pytest.approx(ACC_RMS, rel=1e-12)
    ds = np.array([0.05, 0.10])
    assert angular_change_per_distance(W[:2], ds)[0] == pytest.approx(THETA, rel=1e-12)
    assert spatial_jerk_rms(np.diff(A, axis=0), ds)[0] == pytest.approx(JERK_RMS, rel=1e-12)
    dt = np.diff(T)
    assert temporal_jerk_rms(np.diff(A, axis=0), dt)[0] == pytest.approx(JERK_RMS_T, rel=1e-12)
    assert mean_angular_rate(W[:2], dt)[0] == pytest.approx(THETA_T, rel=1e-12)
    # 2 * 4.08248 + 3 * 0.83333 + 0.5 * 60.41523 = 8.16497 + 2.5 + 30.20761
    assert traversability_cost(ACC_RMS, THETA, JERK_RMS, (2.0, 3.0, 0.5)) == pytest.approx(
        2 * np.sqrt(50 / 3) + 2.5 + 0.5 * np.sqrt(3650), rel=1e-12
    )


def test_cell_costs_one_cell_by_hand():
    out = cell_costs(T, P, A, W, TC)
    assert len(out) == 1
    assert (out.ix[0], out.iy[0]) == (0, 0)
    assert (out.x_m[0], out.y_m[0]) == pytest.approx((0.1, 0.1))
    assert out.n_samples[0] == 3 and out.n_pairs[0] == 2
    assert out.accel_rms_mps2[0] == pytest.approx(ACC_RMS, rel=1e-12)
    assert out.angular_radps[0] == pytest.approx(THETA, rel=1e-12)
    assert out.jerk_rms[0] == pytest.approx(JERK_RMS, rel=1e-12)
    # TC = 4.08248 + 0.83333 + 60.41523 = 65.33105 (w = 1)
    assert out.tc_raw[0] == pytest.approx(ACC_RMS + THETA + JERK_RMS, rel=1e-12)
    assert out.tc_raw[0] == pytest.approx(65.33105, abs=1e-5)


def test_time_domain_by_hand():
    out = cell_costs(T, P, A, W, typed_config("labels", domain="time"))
    assert out.jerk_rms[0] == pytest.approx(JERK_RMS_T, rel=1e-12)
    assert out.angular_radps[0] == pytest.approx(THETA_T, rel=1e-12)
    assert out.tc_raw[0] == pytest.approx(ACC_RMS + THETA_T + JERK_RMS_T, rel=1e-12)


def test_positions_2d_use_planar_distance():
    # Without z, ds1 = 0.06: j1 = 3 / 0.06 = 50 -> RMS sqrt((6400 + 2500) / 2) = sqrt(4450);
    # theta = (0.5 * 0.05 + 1 * 0.06) / 0.11 = 0.085 / 0.11
    out = cell_costs(T, P[:, :2], A, W, TC)
    assert out.jerk_rms[0] == pytest.approx(np.sqrt(4450), rel=1e-12)
    assert out.angular_radps[0] == pytest.approx(0.085 / 0.11, rel=1e-12)


def test_eps_regularises_small_steps_and_standstill():
    # Two samples at the same place: ds = 0 -> j = |(0, 0, 0.01)| / 1e-4 = 100;
    # theta has no distance to normalise by -> 0 (its numerator is 0 too).
    t = np.array([0.0, 0.01])
    p = np.array([[0.1, 0.1, 0.0], [0.1, 0.1, 0.0]])
    a = np.array([[0.0, 0, 3.72], [0, 0, 3.73]])
    w = np.array([[0.0, 0, 0.5], [0, 0, 0.5]])
    out = cell_costs(t, p, a, w, TC)
    assert out.jerk_rms[0] == pytest.approx(100.0, rel=1e-9)
    assert out.angular_radps[0] == 0.0
    # ds = 5e-5 < eps = 1e-4 still divides by eps; with eps_m = 1e-5 it divides by ds:
    # 0.01 / 5e-5 = 200.
    p[1, 0] += 5e-5
    assert cell_costs(t, p, a, w, TC).jerk_rms[0] == pytest.approx(100.0, rel=1e-9)
    assert cell_costs(t, p, a, w, typed_config("labels", eps_m=1e-5)).jerk_rms[0] == pytest.approx(200.0, rel=1e-6)


def test_gravity_removal_by_hand():
    # Gravity (0, 0, -3) in the IMU frame: a' = a + g = (0,0,0), (0,4,0), (0,4,-3)
    # -> RMS sqrt((0 + 16 + 25) / 3) = sqrt(41 / 3); differences (jerk) unchanged.
    g = np.tile([0.0, 0.0, -3.0], (3, 1))
    out = cell_costs(T, P, A, W, typed_config("labels", include_gravity=False), gravity_imu_mps2=g)
    assert out.accel_rms_mps2[0] == pytest.approx(np.sqrt(41 / 3), rel=1e-12)
    assert out.jerk_rms[0] == pytest.approx(JERK_RMS, rel=1e-12)
    with pytest.raises(ValueError, match="gravity_imu_mps2"):
        cell_costs(T, P, A, W, typed_config("labels", include_gravity=False))


def test_gravity_in_imu_frame():
    s = np.sqrt(0.5)
    # Level: (0, 0, -g). Rolled +90 deg about x (IMU y axis points up): R^T (0,0,-g) = (0,-g,0).
    q = np.array([[0.0, 0, 0, 1], [s, 0, 0, s]])
    g = gravity_in_imu_frame(q, (0.0, 0.0, -3.72076))
    np.testing.assert_allclose(g, [[0, 0, -3.72076], [0, -3.72076, 0]], atol=1e-12)


def _four_samples_two_cells():
    # x = 0.05, 0.15 in cell 0; 0.25, 0.35 in cell 1 (y = 0.1); every ds = 0.1.
    t = np.arange(4) * 0.1
    p = np.array([[0.05, 0.1], [0.15, 0.1], [0.25, 0.1], [0.35, 0.1]])
    a = np.array([[0.0, 0, 1], [0, 0, 2], [0, 0, 4], [0, 0, 8]])
    w = np.array([[0.0, 0, 1], [0, 0, 2], [0, 0, 3], [0, 0, 4]])
    return t, p, a, w


def test_differences_inside_cell_by_default():
    # Cell 0: pair (0,1): j = 1 / 0.1 = 10, theta = 1. Cell 1: pair (2,3): j = 4 / 0.1 = 40,
    # theta = 3. The border pair (1,2) is not used.
    out = cell_costs(*_four_samples_two_cells(), TC)
    np.testing.assert_array_equal(out.ix, [0, 1])
    np.testing.assert_array_equal(out.n_pairs, [1, 1])
    np.testing.assert_allclose(out.jerk_rms, [10.0, 40.0], rtol=1e-12)
    np.testing.assert_allclose(out.angular_radps, [1.0, 3.0], rtol=1e-12)
    np.testing.assert_allclose(out.x_m, [0.1, 0.3])


def test_differences_across_cells_option():
    # Cell 0 gets pairs (0,1) and (1,2): j = 10, 20 -> sqrt((100 + 400) / 2) = sqrt(250);
    # theta = (1 * 0.1 + 2 * 0.1) / 0.2 = 1.5. Cell 1 keeps only (2,3): 40 and 3.
    out = cell_costs(*_four_samples_two_cells(), typed_config("labels", diff_across_cells=True))
    np.testing.assert_array_equal(out.n_pairs, [2, 1])
    np.testing.assert_allclose(out.jerk_rms, [np.sqrt(250), 40.0], rtol=1e-12)
    np.testing.assert_allclose(out.angular_radps, [1.5, 3.0], rtol=1e-12)


def test_revisited_cell_does_not_bridge_visits():
    # Cell 0 visited at samples 0,1 and again at 4,5 (cell 1 in between):
    # pairs (0,1) and (4,5) only, n_samples 4, n_pairs 2.
    # j(0,1) = |2-1| / 0.05 = 20; j(4,5) = |6-5| / 0.05 = 20 -> RMS 20 (the gap pair (1,4)
    # would have added |5-2| / 0.03 = 100).
    t = np.arange(6) * 0.1
    x = np.array([0.05, 0.10, 0.25, 0.30, 0.13, 0.18])
    p = np.stack([x, np.full(6, 0.1)], axis=1)
    a = np.zeros((6, 3))
    a[:, 2] = [1, 2, 3, 4, 5, 6]
    out = cell_costs(t, p, a, np.zeros((6, 3)), TC)
    np.testing.assert_array_equal(out.n_samples, [4, 2])
    np.testing.assert_array_equal(out.n_pairs, [2, 1])
    assert out.jerk_rms[0] == pytest.approx(20.0, rel=1e-12)


def test_negative_coordinates_and_order():
    # x = -0.05 -> ix = floor(-0.25) = -1, centre -0.1; cells come out sorted by (ix, iy).
    t = np.arange(6) * 0.1
    p = np.array([[0.05, 0.05], [0.06, 0.05], [-0.05, 0.05], [-0.06, 0.05], [-0.05, -0.3], [-0.06, -0.3]])
    out = cell_costs(t, p, np.ones((6, 3)), np.zeros((6, 3)), TC)
    np.testing.assert_array_equal(out.ix, [-1, -1, 0])
    np.testing.assert_array_equal(out.iy, [-2, 0, 0])
    np.testing.assert_allclose(out.x_m, [-0.1, -0.1, 0.1])
    np.testing.assert_allclose(out.y_m, [-0.3, 0.1, 0.1])


def test_single_sample_cell_is_dropped_and_counted():
    t = np.arange(4) * 0.1
    p = np.array([[0.05, 0.1], [0.1, 0.1], [0.15, 0.1], [0.25, 0.1]])  # last one alone in cell 1
    out = cell_costs(t, p, np.ones((4, 3)), np.zeros((4, 3)), TC)
    np.testing.assert_array_equal(out.ix, [0])
    c = out.counts
    assert (c.n_cells_dropped, c.n_samples_in_dropped_cells, c.n_used) == (1, 1, 3)
    # min_samples 4 drops the 3-sample cell as well.
    assert len(cell_costs(t, p, np.ones((4, 3)), np.zeros((4, 3)), typed_config("labels", min_samples=4))) == 0


def _random_stream(n, seed):
    rng = np.random.default_rng(seed)
    t = np.cumsum(rng.uniform(0.004, 0.006, n))
    heading = np.cumsum(rng.normal(0, 0.05, n))
    step = rng.uniform(0.0, 0.004, n)
    p = np.stack([np.cumsum(step * np.cos(heading)), np.cumsum(step * np.sin(heading)), rng.normal(0, 0.002, n)], 1)
    a = rng.normal([0, 0, 3.7], 0.5, (n, 3))
    w = rng.normal(0, 0.3, (n, 3))
    return t, p, a, w


def test_nan_and_out_of_order_are_counted_and_dropped():
    t, p, a, w = _random_stream(300, seed=1)
    bad_t, bad_p, bad_a, bad_w = t.copy(), p.copy(), a.copy(), w.copy()
    bad_a[20, 1] = np.nan
    bad_p[40, 0] = np.nan
    bad_w[60, 2] = np.inf
    bad_t[80] = bad_t[79]  # duplicate stamp
    bad_t[120] = bad_t[100]  # jumps back
    dropped = [20, 40, 60, 80, 120]
    out = cell_costs(bad_t, bad_p, bad_a, bad_w, TC)
    assert (out.counts.n_input, out.counts.n_nonfinite, out.counts.n_out_of_order) == (300, 3, 2)
    keep = np.setdiff1d(np.arange(300), dropped)
    ref = cell_costs(t[keep], p[keep], a[keep], w[keep], TC)
    np.testing.assert_array_equal(out.ix, ref.ix)
    np.testing.assert_array_equal(out.tc_raw, ref.tc_raw)
    assert np.isfinite(out.tc_raw).all()
    assert out.counts.n_used + out.counts.n_samples_in_dropped_cells == 300 - 5


def _reference_cell_costs(t, p, a, w, cell_size_m, eps_m):
    """Slow per-cell loop over the paper's formula, for the vectorised version."""
    keys = [tuple(k) for k in np.floor(p[:, :2] / cell_size_m).astype(int)]
    result = {}
    for key in sorted(set(keys)):
        idx = [i for i, k in enumerate(keys) if k == key]
        pairs = [i for i in idx if i + 1 < len(keys) and keys[i + 1] == key]
        if len(pairs) == 0:
            continue
        acc = np.sqrt(np.mean([np.dot(a[i], a[i]) for i in idx]))
        ds = [np.linalg.norm(p[i + 1] - p[i]) for i in pairs]
        theta = sum(np.linalg.norm(w[i]) * d for i, d in zip(pairs, ds)) / sum(ds) if sum(ds) > 0 else 0.0
        jerk = np.sqrt(np.mean([np.sum(((a[i + 1] - a[i]) / max(d, eps_m)) ** 2) for i, d in zip(pairs, ds)]))
        result[key] = (acc + theta + jerk, len(idx), len(pairs))
    return result


def test_vectorised_matches_per_cell_loop():
    t, p, a, w = _random_stream(3000, seed=2)
    out = cell_costs(t, p, a, w, TC)
    ref = _reference_cell_costs(t, p, a, w, 0.2, 1e-4)
    assert len(ref) > 20
    got = {(int(i), int(j)): (c, n, m) for i, j, c, n, m in zip(out.ix, out.iy, out.tc_raw, out.n_samples, out.n_pairs)}
    assert set(got) == set(ref)
    for key, (tc, n, m) in ref.items():
        assert got[key][1:] == (n, m)
        assert got[key][0] == pytest.approx(tc, rel=1e-10)


def test_spatial_domain_is_speed_invariant_and_time_domain_is_not():
    # The same straight path at 0.1 and 0.3 m/s, 200 Hz; the terrain makes a(x) and w(x)
    # depend on position only. Spatial jerk ~ |da/ds| stays; time jerk scales with speed.
    def drive(speed_mps, cfg):
        t = np.arange(0.0, 4.0 / speed_mps, 0.005)
        x = 0.02 + speed_mps * t
        p = np.stack([x, np.full_like(x, 0.1)], 1)
        a = np.stack([np.zeros_like(x), 0.3 * np.cos(2 * np.pi * x / 0.5), 3.7 + np.sin(2 * np.pi * x / 0.5)], 1)
        w = np.stack([0.2 * np.sin(2 * np.pi * x / 0.7), np.zeros_like(x), np.zeros_like(x)], 1)
        return cell_costs(t, p, a, w, cfg)

    slow, fast = drive(0.1, typed_config("labels")), drive(0.3, typed_config("labels"))
    np.testing.assert_array_equal(slow.ix, fast.ix)
    np.testing.assert_allclose(fast.jerk_rms, slow.jerk_rms, rtol=0.05)
    slow_t, fast_t = (
        drive(0.1, typed_config("labels", domain="time")),
        drive(0.3, typed_config("labels", domain="time")),
    )
    np.testing.assert_allclose(fast_t.jerk_rms / slow_t.jerk_rms, 3.0, rtol=0.05)


def test_shape_errors_and_config():
    with pytest.raises(ValueError, match="accel_mps2"):
        cell_costs(T, P, A[:2], W, TC)
    with pytest.raises(ValueError, match="domain"):
        typed_config("labels", domain="frequency")
    with pytest.raises(ValueError, match="min_samples"):
        typed_config("labels", min_samples=1)


def test_default_yaml_builds_the_paper_config():
    tc = typed_config("labels")
    assert (tc.cell_size_m, tc.eps_m, tuple(tc.weights), tc.include_gravity, tc.diff_across_cells, tc.domain) == (
        0.2,
        1e-4,
        (1.0, 1.0, 1.0),
        True,
        False,
        "spatial",
    )
    with pytest.raises(ConfigError, match=r"^labels\.cell_size: Key 'cell_size' not in 'LabelsConfig'$"):
        to_typed({"cell_size": 0.2}, LabelsConfig, "labels")


def test_readings_beyond_the_imu_limits_are_counted_and_dropped():
    t, p, a, w = _random_stream(300, seed=4)
    bad_a, bad_w = a.copy(), w.copy()
    bad_a[30, 0] = 1e300  # finite: made tc_raw inf
    bad_a[50, 2] = 230_471.0  # 3.5 m/s^2 with a flipped exponent bit
    bad_w[70, 1] = -36.0  # beyond 2000 deg/s = 34.9 rad/s
    bad_a[90, 1] = np.nan  # non-finite is counted apart
    out = cell_costs(t, p, bad_a, bad_w, TC)
    assert (out.counts.n_nonfinite, out.counts.n_implausible, out.counts.n_out_of_order) == (1, 3, 0)
    keep = np.setdiff1d(np.arange(300), [30, 50, 70, 90])
    np.testing.assert_array_equal(out.tc_raw, cell_costs(t[keep], p[keep], a[keep], w[keep], TC).tc_raw)
    # At the limit is still a reading; no limit lets everything finite through.
    at_limit = a.copy()
    at_limit[30, 0] = 160.0
    assert cell_costs(t, p, at_limit, w, TC).counts.n_implausible == 0
    unlimited = cell_costs(t, p, bad_a, bad_w, typed_config("labels", max_abs_accel_mps2=None, max_abs_gyro_radps=None))
    assert unlimited.counts.n_implausible == 0 and not np.isfinite(unlimited.tc_raw).all()


@pytest.mark.parametrize(
    ("field", "value", "message"),
    [
        ("include_gravity", "maybe", "labels.include_gravity: Value 'maybe' is not a valid bool (type str)"),
        ("cell_size_m", "abc", "labels.cell_size_m: Value 'abc' of type 'str' could not be converted to Float"),
        ("eps_m", True, "labels.eps_m: Value 'True' of type 'bool' could not be converted to Float"),
        ("min_samples", 2.5, "labels.min_samples: Value '2.5' of type 'float' could not be converted to Integer"),
    ],
)
def test_config_values_of_the_wrong_type_name_the_key(field, value, message):
    # the schema's types (what composition checks); "no"/"off" are YAML's false (test_config_schema)
    with pytest.raises(ValueError) as err:
        to_typed({field: value}, LabelsConfig, "labels")
    assert str(err.value) == message


def test_config_values_out_of_range_name_the_key():
    with pytest.raises(ConfigError) as err:
        typed_config("labels", max_abs_accel_mps2=0.0)
    assert str(err.value) == "labels.max_abs_accel_mps2: must be > 0 or null, got 0.0"
