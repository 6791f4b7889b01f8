"""Bayesian kernel interpolation (paper, Data Production) against its formula and brute force."""

import numpy as np
import pytest

from marstrav.config_types import to_typed
from marstrav.labels.bgk import (
    BGKConfig,
    TCMap,
    interpolate_tc_grid,
    interpolate_tc_points,
    sparse_kernel,
)
from marstrav.testing.config import typed_config


def test_kernel_formula():
    for r in (1.0, 2.5):
        assert sparse_kernel(0.0, r) == 1.0
        assert sparse_kernel(r, r) == 0.0
        assert sparse_kernel(1.5 * r, r) == 0.0
        # d = r/2: (2 + cos(pi)) / 3 * (1/2) + sin(pi) / (2 pi) = 1/3 * 1/2 = 1/6
        assert sparse_kernel(r / 2, r) == pytest.approx(1 / 6, abs=1e-15)
        # d = r/4: (2 + cos(pi/2)) / 3 * (3/4) + sin(pi/2) / (2 pi) = 1/2 + 1/(2 pi) = 0.659155
        assert sparse_kernel(r / 4, r) == pytest.approx(0.5 + 1 / (2 * np.pi), abs=1e-15)
        d = np.linspace(0.0, r, 100001)
        k = sparse_kernel(d, r)
        assert (np.diff(k) <= 1e-15).all()  # non-increasing up to rounding
        assert (k >= 0).all() and (k <= 1).all()
        assert (sparse_kernel(np.linspace(r, 3 * r, 50), r) == 0).all()


def _brute_force(qx, qy, cx, cy, tc, r):
    """O(N*M) sum K TC / sum K, straight from the paper's equations."""
    d = np.hypot(qx.ravel()[:, None] - cx[None, :], qy.ravel()[:, None] - cy[None, :])
    kern = np.where(
        d <= r, (2 + np.cos(2 * np.pi * d / r)) / 3 * (1 - d / r) + np.sin(2 * np.pi * d / r) / (2 * np.pi), 0.0
    )
    kern = np.maximum(kern, 0.0)
    den = kern.sum(1)
    with np.errstate(invalid="ignore", divide="ignore"):
        return (kern @ tc) / den, den


def _random_cells(rng, n, span):
    flat = rng.choice(span * span, size=n, replace=False)
    return flat // span - span // 2, flat % span - 3, rng.uniform(0.0, 5.0, n)


@pytest.mark.parametrize("resolution_m", [0.05, 0.04, 0.1])  # k = 4, 5 (odd), 2
def test_grid_matches_brute_force(resolution_m):
    rng = np.random.default_rng(7)
    ix, iy, tc = _random_cells(rng, 60, 20)
    cfg = typed_config("labels.bgk", radius_m=1.0, resolution_m=resolution_m, support_threshold=0.3)
    out = interpolate_tc_grid(ix, iy, tc, 0.2, cfg)
    gx, gy = np.meshgrid(out.geometry.centres_x_m(), out.geometry.centres_y_m(), indexing="ij")
    ref, den = _brute_force(gx, gy, (ix + 0.5) * 0.2, (iy + 0.5) * 0.2, tc, 1.0)
    ref, den = ref.reshape(gx.shape), den.reshape(gx.shape)
    np.testing.assert_allclose(out.support, den, atol=1e-9, rtol=0)
    np.testing.assert_array_equal(out.mask, den > 0.3)
    assert out.mask.sum() > 1000 and (~out.mask).sum() > 1000
    np.testing.assert_allclose(out.values[out.mask], ref[out.mask], atol=1e-9, rtol=0)
    assert np.isnan(out.values[~out.mask]).all()
    # The grid spans the box of cells grown by r: support vanishes on its rim.
    assert out.support[0].max() == 0 and out.support[-1].max() == 0


def test_points_match_brute_force():
    rng = np.random.default_rng(3)
    ix, iy, tc = _random_cells(rng, 80, 25)
    cxy = np.stack([(ix + 0.5) * 0.2, (iy + 0.5) * 0.2], 1)
    q = rng.uniform(cxy.min(0) - 1.2, cxy.max(0) + 1.2, (4000, 2))
    q[:5] = cxy[:5]  # exactly on cells: d = 0
    cfg = typed_config("labels.bgk", support_threshold=0.5)
    values, mask, support = interpolate_tc_points(q, cxy, tc, cfg)
    ref, den = _brute_force(q[:, 0], q[:, 1], cxy[:, 0], cxy[:, 1], tc, 1.0)
    np.testing.assert_allclose(support, den, atol=1e-9, rtol=0)
    np.testing.assert_array_equal(mask, den > 0.5)
    np.testing.assert_allclose(values[mask], ref[mask], atol=1e-9, rtol=0)
    assert np.isnan(values[~mask]).all() and (~mask).sum() > 100


def test_support_mask_of_one_cell():
    # One cell at (0.1, 0.1) with TC 2.5: labelled exactly where K(d) > 0.5, i.e. d < 0.3204 m
    # (K(0.32) = 0.5006, K(0.33) = 0.478), always with the cell's own value; zero support
    # beyond r = 1 m.
    cfg = typed_config("labels.bgk", radius_m=1.0, resolution_m=0.01, support_threshold=0.5)
    out = interpolate_tc_grid([0], [0], [2.5], 0.2, cfg)
    gx, gy = np.meshgrid(out.geometry.centres_x_m(), out.geometry.centres_y_m(), indexing="ij")
    d = np.hypot(gx - 0.1, gy - 0.1)
    np.testing.assert_array_equal(out.mask, sparse_kernel(d) > 0.5)
    assert out.mask[d < 0.32].all() and not out.mask[d > 0.33].any()
    np.testing.assert_allclose(out.values[out.mask], 2.5, rtol=1e-12)
    assert (out.support[d > 1.0] == 0).all()
    # The cell centre is a node, with K(0) = 1.
    i, j = np.unravel_index(np.argmin(d), d.shape)
    assert d[i, j] < 1e-12 and out.support[i, j] == 1.0


def test_between_two_cells_by_hand():
    # Cells at x = 0.1 (TC 1) and x = 0.5 (TC 3), y = 0.1. The node at x = 0.2 is 0.1 m from
    # the first and 0.3 m from the second: K(0.1) = 0.936254, K(0.3) = 0.545928, so
    # TC_hat = (0.936254 * 1 + 0.545928 * 3) / (0.936254 + 0.545928) = 2.574038 / 1.482182 = 1.736654.
    out = interpolate_tc_grid([0, 2], [0, 0], [1.0, 3.0], 0.2, typed_config("labels.bgk", resolution_m=0.1))
    i, j = np.rint(out.geometry.fractional_index(0.2, 0.1)).astype(int)
    k1, k3 = 0.936254026691348, 0.5459280470406437
    assert out.values[i, j] == pytest.approx((k1 + 3 * k3) / (k1 + k3), rel=1e-12)
    assert out.values[i, j] == pytest.approx(1.736654, abs=1e-6)


def test_bounds_give_the_same_nodes():
    rng = np.random.default_rng(5)
    ix, iy, tc = _random_cells(rng, 40, 15)
    cfg = typed_config("labels.bgk", resolution_m=0.05)
    full = interpolate_tc_grid(ix, iy, tc, 0.2, cfg)
    part = interpolate_tc_grid(ix, iy, tc, 0.2, cfg, bounds_xy_m=(-0.3, 0.62, 0.0, 0.81))
    fi, fj = np.rint(full.geometry.fractional_index(*part.geometry.origin_xy_m)).astype(int)
    nx, ny = part.geometry.shape
    assert part.geometry.centres_x_m()[0] >= -0.3 - 1e-9 and part.geometry.centres_x_m()[-1] <= 0.62
    assert (nx, ny) == (19, 17)  # nodes at 0.1 + 0.05 m k: x -0.30..0.60, y 0.00..0.80
    np.testing.assert_allclose(part.support, full.support[fi : fi + nx, fj : fj + ny], atol=1e-12)
    np.testing.assert_array_equal(part.mask, full.mask[fi : fi + nx, fj : fj + ny])


def test_errors_and_round_trip(tmp_path):
    with pytest.raises(ValueError, match="must divide"):
        interpolate_tc_grid([0], [0], [1.0], 0.2, typed_config("labels.bgk", resolution_m=0.03))
    with pytest.raises(ValueError, match="non-finite"):
        interpolate_tc_grid([0, 1], [0, 0], [1.0, np.nan], 0.2, typed_config("labels.bgk"))
    with pytest.raises(ValueError, match="no TC cells"):
        interpolate_tc_grid([], [], [], 0.2, typed_config("labels.bgk"))
    out = interpolate_tc_grid([0, 3], [1, 2], [1.0, 2.0], 0.2, typed_config("labels.bgk"))
    out.save_npz(tmp_path / "map.npz")
    back = TCMap.load_npz(tmp_path / "map.npz")
    assert back.geometry == out.geometry
    np.testing.assert_array_equal(back.values, out.values)
    np.testing.assert_array_equal(back.mask, out.mask)


def test_default_yaml():
    bgk = typed_config("labels.bgk")
    assert (bgk.radius_m, bgk.resolution_m) == (1.0, 0.05)
    with pytest.raises(ValueError, match=r"^labels\.bgk\.radius: Key 'radius' not in 'BGKConfig'$"):
        to_typed({"radius": 1.0}, BGKConfig, "labels.bgk")
