"""Baselines: the constant predictor, and the geometric costmap's features and fit."""

import numpy as np
import pytest
from omegaconf import OmegaConf

from marstrav.bev_grid import BevGrid
from marstrav.config import CONF_DIR
from marstrav.evaluation.baselines import (
    ConstantPredictor,
    GeometricCostmap,
    TrainingFrame,
    geometric_features,
    predict_batch,
)

GRID = BevGrid(
    x_min_m=0.0, x_max_m=4.0, y_min_m=-2.0, y_max_m=2.0, z_min_m=-3.0, z_max_m=3.0, cell_size_m=0.2
)  # 20 x 20 cells


def ground(rng, n_points=20000, slope_x=0.0, slope_y=0.0, noise_m=0.0, step_m=0.0, step_x_m=2.0):
    """Points (n, 6) on z = slope_x x + slope_y y (+ step_m beyond x = step_x_m) + noise; colour 0.5."""
    x = rng.uniform(GRID.x_min_m, GRID.x_max_m, n_points)
    y = rng.uniform(GRID.y_min_m, GRID.y_max_m, n_points)
    z = slope_x * x + slope_y * y + step_m * (x >= step_x_m) + rng.normal(0.0, noise_m, n_points)
    return np.column_stack([x, y, z, np.full((n_points, 3), 0.5)])


def test_constant_predictor_is_the_pooled_training_mean():
    label = np.zeros((2, *GRID.shape))
    mask = np.zeros((2, *GRID.shape), bool)
    mask[0, 0, 0], label[0, 0, 0] = True, 0.8  # one cell at 0.8, three at 0.2: mean 0.35, not 0.5
    mask[1, 0, :3], label[1, 0, :3] = True, 0.2
    frames = [TrainingFrame(np.zeros((0, 6)), label[f], mask[f]) for f in range(2)]
    model = ConstantPredictor(GRID).fit(frames)
    assert model.mean_tc == pytest.approx(0.35)
    prediction = model.predict(np.zeros((5, 6)), np.ones(5, bool))
    assert prediction.shape == GRID.shape and np.allclose(prediction, 0.35)


def test_plane_slope_is_recovered_and_a_plane_is_smooth():
    features = geometric_features(ground(np.random.default_rng(0), slope_x=0.3, slope_y=0.1), GRID)
    interior = (slice(1, -1), slice(1, -1))
    assert np.allclose(features.slope[interior], np.hypot(0.3, 0.1), rtol=0.01)
    assert np.nanmax(features.roughness_m[interior]) < 1e-3
    # A 3-cell (0.6 m) window on this plane spans at most 0.6 (0.3 + 0.1) = 0.24 m.
    assert np.nanmax(features.step_height_m[interior]) <= 0.24 + 1e-9


def test_step_height_and_roughness_in_metres():
    rng = np.random.default_rng(1)
    step = geometric_features(ground(rng, step_m=0.25, step_x_m=2.0), GRID)
    edge_row, far_row = 10, 3  # cells i = 9, 10 touch the step at x = 2.0 m; i = 3 is 1.2 m away
    assert np.allclose(step.step_height_m[[9, 10], 1:-1], 0.25)
    assert np.allclose(step.step_height_m[far_row], 0.0)
    assert step.step_height_m[edge_row].min() > 0.2
    rough = geometric_features(ground(rng, n_points=40000, noise_m=0.02), GRID)
    assert np.nanmedian(rough.roughness_m) == pytest.approx(0.02, rel=0.05)
    assert np.nanmedian(rough.slope) < 0.05


def synthetic_frames(n_frames=6, seed=2):
    """Varied ground; labels exactly linear in the features: 0.05 + 0.4 slope + 0.6 step + 2.0 roughness."""
    rng = np.random.default_rng(seed)
    frames = []
    for _ in range(n_frames):
        points = ground(
            rng,
            n_points=8000,
            slope_x=rng.uniform(-0.3, 0.3),
            slope_y=rng.uniform(-0.3, 0.3),
            noise_m=rng.uniform(0.0, 0.03),
            step_m=rng.uniform(0.0, 0.2),
            step_x_m=rng.uniform(1, 3),
        )
        features = geometric_features(points, GRID)
        mask = features.n_points > 0
        label = np.where(mask, 0.05 + features.stacked() @ np.array([0.4, 0.6, 2.0]), 0.0)
        frames.append(TrainingFrame(points, label, mask))
    return frames


def test_geometric_fit_recovers_the_weights_of_a_linear_relation():
    frames = synthetic_frames()
    model = GeometricCostmap(GRID).fit(frames)
    assert model.weights == pytest.approx([0.05, 0.4, 0.6, 2.0], abs=1e-6)
    prediction = model.predict(frames[0].points)
    assert np.allclose(prediction[frames[0].mask], np.clip(frames[0].label[frames[0].mask], 0, 1), atol=1e-5)


def test_cells_without_points_get_the_training_mean_and_padding_is_ignored():
    frames = synthetic_frames()
    model = GeometricCostmap(GRID).fit(frames)
    training_mean = ConstantPredictor(GRID).fit(frames).mean_tc
    points = frames[0].points[frames[0].points[:, 0] < 2.0]  # nothing ahead of x = 2 m
    padded = np.vstack([points, np.tile([[3.0, 0.0, 9.0, 0, 0, 0]], (50, 1))])  # junk in the padding
    valid = np.arange(len(padded)) < len(points)
    prediction = model.predict(padded, valid)
    assert np.allclose(prediction[10:], training_mean)  # cells i >= 10 (x >= 2 m) hold no point
    assert not np.allclose(prediction[:10], training_mean)
    assert np.array_equal(prediction, model.predict(points))
    assert ((prediction >= 0) & (prediction <= 1)).all()
    batch = predict_batch(model, padded[None].repeat(2, 0), valid[None].repeat(2, 0))
    assert batch.shape == (2, *GRID.shape) and np.array_equal(batch[1], prediction)


def test_fitted_baselines_round_trip_through_dicts():
    frames = synthetic_frames(n_frames=3)
    cfg = OmegaConf.load(CONF_DIR / "eval" / "default.yaml").baselines.geometric
    model = GeometricCostmap(GRID, **cfg).fit(frames)
    again = GeometricCostmap.from_dict(GRID, model.to_dict())
    assert np.array_equal(again.predict(frames[1].points), model.predict(frames[1].points))
    constant = ConstantPredictor(GRID).fit(frames)
    assert ConstantPredictor.from_dict(GRID, constant.to_dict()).mean_tc == constant.mean_tc
