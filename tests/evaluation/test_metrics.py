"""Pooled cell metrics, groups, accumulated route TC and the (paired) bootstrap, by hand."""

import math
from types import SimpleNamespace

import numpy as np
import pytest
from omegaconf import OmegaConf

from marstrav.bev_grid import BevGrid
from marstrav.config import CONF_DIR, compose
from marstrav.config_types import to_typed
from marstrav.evaluation.metrics import (
    BootstrapConfig,
    ErrorAccumulator,
    ErrorSums,
    accumulated_route_tc,
    bootstrap_interval,
    error_sums,
    observed_masks,
    paired_bootstrap_delta,
    pooled_error,
    resample_counts,
)
from marstrav.evaluation.results import RowResult
from marstrav.evaluation.stage import RowAccumulators
from marstrav.testing.config import typed_config


def two_frames():
    """Frame 0: one labelled cell, |e| = 0.4. Frame 1: three labelled cells, |e| = 0, 0.1, 0.1.

    Unlabelled cells carry large errors that must not count.
    """
    label = np.zeros((2, 2, 2))
    predicted = np.full((2, 2, 2), 0.9)  # |e| = 0.9 wherever unlabelled
    mask = np.zeros((2, 2, 2), bool)
    mask[0, 0, 0], predicted[0, 0, 0] = True, 0.4
    label[1, 0, :] = 0.5
    label[1, 1, 0] = 0.2
    mask[1, 0, :] = mask[1, 1, 0] = True
    predicted[1, 0, 0], predicted[1, 0, 1], predicted[1, 1, 0] = 0.5, 0.6, 0.1
    return predicted, label, mask


def test_pooled_error_is_over_cells_not_a_mean_of_frame_means():
    predicted, label, mask = two_frames()
    pooled = pooled_error(predicted, label, mask)
    # Pooled: (0.4 + 0 + 0.1 + 0.1) / 4 = 0.15; MSE (0.16 + 0 + 0.01 + 0.01) / 4 = 0.045.
    assert pooled.mae == pytest.approx(0.15)
    assert pooled.mse == pytest.approx(0.045)
    assert pooled.n_cells == 4
    mean_of_means = (0.4 + 0.2 / 3) / 2  # 0.2333: what the metric must not be
    assert abs(pooled.mae - mean_of_means) > 0.05
    assert error_sums(predicted, label, mask, ["a", "b"]).pooled() == pooled


def test_metrics_per_group_and_streamed_batches_agree():
    predicted, label, mask = two_frames()
    by_speed = error_sums(predicted, label, mask, [0.5, 1.0]).per_key()
    assert by_speed[0.5].mae == pytest.approx(0.4) and by_speed[0.5].n_cells == 1
    assert by_speed[1.0].mae == pytest.approx(0.2 / 3) and by_speed[1.0].mse == pytest.approx(0.02 / 3)
    # Two batches of the same group pool like one (frames 0 and 1 are both "plains").
    accumulator = ErrorAccumulator()
    accumulator.add(predicted[:1], label[:1], mask[:1], ["plains"])
    accumulator.add(predicted[1:], label[1:], mask[1:], ["plains"])
    by_terrain = accumulator.sums().per_key()
    assert by_terrain["plains"].mae == pytest.approx(0.15) and by_terrain["plains"].n_cells == 4


def test_observed_cell_metrics_by_hand():
    """two_frames() on a 2 x 2 grid of 0.2 m cells, scored on all and on observed labelled cells."""
    predicted, label, mask = two_frames()
    grid = BevGrid(x_min_m=0.0, x_max_m=0.4, y_min_m=0.0, y_max_m=0.4, z_min_m=-3.0, z_max_m=3.0, cell_size_m=0.2)
    # (B, N, 6) padded clouds. Frame 0: one point, in its unlabelled cell (0, 1). Frame 1: points in
    # cells (0, 1) and (1, 0); cell (0, 0) gets only a padding point and one above z_max (3 m): unobserved.
    points = np.zeros((2, 4, 6), np.float32)
    valid = np.zeros((2, 4), bool)
    points[0, 0, :3], valid[0, 0] = (0.1, 0.3, 0.0), True
    points[1, :3, :3], valid[1, :3] = [(0.05, 0.25, 0.0), (0.3, 0.1, 0.1), (0.1, 0.1, 5.0)], True
    points[1, 3, :3] = (0.1, 0.1, 0.0)  # padding
    observed = observed_masks(points, valid, grid)
    assert observed.tolist() == [[[False, True], [False, False]], [[False, True], [True, False]]]
    # Row "worse": frame 1's labelled but unobserved cell (0, 0) errs by 0.3 instead of 0.
    worse = predicted.copy()
    worse[1, 0, 0] = 0.8
    metas = [
        SimpleNamespace(base_route_id="a", speed_mps=0.5, terrain="plains"),
        SimpleNamespace(base_route_id="b", speed_mps=1.0, terrain="plains"),
    ]
    accumulators = RowAccumulators(("full", "worse"))
    for row, values in (("full", predicted), ("worse", worse)):
        accumulators.add(row, values, label, mask, observed, metas, "base_route_id")
    config = typed_config("eval.bootstrap", n_boot=50)
    full_all, full_observed = (accumulators.by_unit["full"].sums(), accumulators.by_unit_observed["full"].sums())
    # All labelled cells: |e| = 0.4; 0, 0.1, 0.1 -> MAE 0.6 / 4 = 0.15. Observed: frame 0 has none,
    # frame 1 keeps (0, 1) and (1, 0): |e| = 0.1, 0.1 -> MAE 0.1, MSE 0.01 over 2 cells.
    assert full_all.pooled() == pytest.approx(pooled_error(predicted, label, mask))
    assert full_all.pooled().mae == pytest.approx(0.15)
    assert full_observed.pooled().mae == pytest.approx(0.1) and full_observed.pooled().mse == pytest.approx(0.01)
    assert full_observed.n_cells.tolist() == [0, 2]  # routes a, b
    worse_all = RowResult.from_error_sums(accumulators.by_unit["worse"].sums(), full_all, config)
    worse_observed = RowResult.from_error_sums(accumulators.by_unit_observed["worse"].sums(), full_observed, config)
    # All cells: MAE (0.4 + 0.3 + 0.1 + 0.1) / 4 = 0.225, ΔMAE +0.075; observed cells: unchanged, ΔMAE 0.
    assert worse_all.mae == pytest.approx(0.225) and worse_all.delta_mae == pytest.approx(0.075)
    assert (worse_observed.mae, worse_observed.delta_mae) == (pytest.approx(0.1), 0.0)
    assert worse_observed.delta_mae_ci == (0.0, 0.0) and worse_observed.n_routes == 1
    # The speed and terrain groups stay on all labelled cells.
    assert accumulators.by_speed["worse"].sums().per_key()[1.0].mae == pytest.approx(0.5 / 3)


def test_error_sums_round_trip_through_json():
    sums = error_sums(*two_frames(), ["r1", "r2"])
    back = ErrorSums.from_dict(sums.to_dict())
    assert back.keys == sums.keys and np.array_equal(back.sum_abs, sums.sum_abs)
    assert np.array_equal(back.n_cells, sums.n_cells)


@pytest.mark.parametrize("yaw_rad", [0.0, math.pi / 2, 2.5])
def test_accumulated_tc_on_a_straight_three_frame_route(yaw_rad):
    # 1 m cells, x in [-1, 3) (4 cells, one behind the rover), one cell across y.
    grid = BevGrid(x_min_m=-1.0, x_max_m=3.0, y_min_m=-0.5, y_max_m=0.5, z_min_m=-3.0, z_max_m=3.0, cell_size_m=1.0)
    # Frame f (rover at x = f, heading +x) predicts 0.1 (f + 1) + 0.01 i in cell i.
    predicted = np.array([[0.1 * (f + 1) + 0.01 * i for i in range(4)] for f in range(3)])[:, :, None]
    route_x = np.array([0.5, 1.5, 2.5, 3.5, 5.5])  # the last cell is beyond every frame's grid
    measured = np.array([0.1, 0.2, 0.3, 0.4, 0.9])
    # By hand (cells seen ahead, x > 0): 0.5 <- f0 i1; 1.5 <- f0 i2, f1 i1; 2.5 <- f0 i3, f1 i2, f2 i1;
    # 3.5 <- f1 i3, f2 i2. Means 0.11, 0.165, 0.22, 0.275; sum 0.77.
    c, s = math.cos(yaw_rad), math.sin(yaw_rad)
    rotate = np.array([[c, -s], [s, c]])  # the whole scene turned by yaw: the answer stays
    poses = np.column_stack([np.column_stack([np.arange(3.0), np.zeros(3)]) @ rotate.T, np.full(3, yaw_rad)])
    cells = np.column_stack([route_x, np.zeros(5)]) @ rotate.T
    route = accumulated_route_tc(predicted, poses, cells, measured, grid)
    assert route.cell_predicted[:4] == pytest.approx([0.11, 0.165, 0.22, 0.275])
    assert math.isnan(route.cell_predicted[4])
    assert route.predicted == pytest.approx(0.77)
    assert route.measured == pytest.approx(1.0)  # 0.9 of the unseen cell left out of both sums
    assert (route.n_cells_seen, route.n_cells) == (4, 5)


def routes(n_routes, seed=0, cells_per_route=50):
    """Synthetic per-route sums: route-level error levels vary, as real routes do."""
    rng = np.random.default_rng(seed)
    level = rng.uniform(0.05, 0.15, n_routes)
    n_cells = rng.integers(cells_per_route // 2, cells_per_route * 2, n_routes)
    sum_abs = level * n_cells
    return ErrorSums(tuple(f"route{r:03d}" for r in range(n_routes)), sum_abs, sum_abs * level * 1.3, n_cells)


def test_bootstrap_interval_contains_the_estimate_and_narrows_with_more_routes():
    config = typed_config("eval.bootstrap", n_boot=1000, alpha=0.05, seed=1)
    few, many = bootstrap_interval(routes(5), config), bootstrap_interval(routes(80), config)
    for result in (few, many):
        assert result.mae.low <= result.mae.value <= result.mae.high
        assert result.mse.low <= result.mse.value <= result.mse.high
    assert (many.mae.high - many.mae.low) < 0.5 * (few.mae.high - few.mae.low)
    assert bootstrap_interval(routes(5), config) == few  # seeded


def test_paired_bootstrap_of_identical_rows_is_exactly_zero():
    sums = routes(12)
    delta = paired_bootstrap_delta(sums, sums, typed_config("eval.bootstrap", n_boot=500))
    assert (delta.mae.value, delta.mae.low, delta.mae.high) == (0.0, 0.0, 0.0)
    assert (delta.mse.value, delta.mse.low, delta.mse.high) == (0.0, 0.0, 0.0)


def test_pairing_removes_the_route_to_route_spread():
    reference = routes(12)
    worse = ErrorSums(
        reference.keys, reference.sum_abs + 0.01 * reference.n_cells, reference.sum_sq, reference.n_cells
    )  # every cell 0.01 worse in |e|
    config = typed_config("eval.bootstrap", n_boot=500)
    delta = paired_bootstrap_delta(worse, reference, config)
    assert delta.mae.value == pytest.approx(0.01)
    assert delta.mae.low == pytest.approx(0.01) and delta.mae.high == pytest.approx(0.01)
    unpaired = bootstrap_interval(reference, config).mae
    assert unpaired.high - unpaired.low > 0.01  # the unpaired spread would swamp the difference


def test_paired_bootstrap_refuses_rows_on_different_routes():
    with pytest.raises(ValueError, match="different units"):
        paired_bootstrap_delta(routes(5), routes(6), typed_config("eval.bootstrap", n_boot=10))


def test_resample_counts_draw_n_units_per_resample():
    counts = resample_counts(7, 300, seed=2)
    assert counts.shape == (300, 7) and (counts.sum(axis=1) == 7).all()
    assert counts.mean() == pytest.approx(1.0, abs=0.05)


def test_eval_config_composes_into_the_bootstrap_config():
    listed = any(
        "eval" in (e if isinstance(e, str) else str(list(e))) for e in OmegaConf.load(CONF_DIR / "config.yaml").defaults
    )
    cfg = compose([] if listed else ["+eval=default"])
    config = to_typed(cfg.eval.bootstrap, BootstrapConfig, "eval.bootstrap")
    assert (config.n_boot, config.alpha, config.seed) == (1000, 0.05, cfg.seed)
