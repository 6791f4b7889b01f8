"""Augmentation: points and BEV labels move together; noise has the asked sigma."""

import dataclasses
import math

import numpy as np
import pytest

from marstrav.config_types import to_typed
from marstrav.data.augment import AugmentConfig, augment_frame, move_bev, move_points
from marstrav.data.shards import index_grid
from marstrav.testing.dataset import SYNTHETIC_GRID

# 20 x 20 cells of 0.2 m centred on base_link: cell (i, j) has its centre at
# x = -2 + (i + 0.5) 0.2, y = -2 + (j + 0.5) 0.2.
GRID = index_grid(SYNTHETIC_GRID)
# Every augmentation off, every frame's image eligible for noise: tests switch on what they test.
NO_AUGMENT = AugmentConfig(
    rotation_max_deg=0.0, translation_max_m=0.0, point_noise_std_m=0.0, image_noise_std=0.0, image_noise_prob=1.0
)


def one_labelled_cell(i=3, j=5, value=0.7):
    label = np.zeros(GRID.shape, np.float32)
    label[i, j] = value
    return label, np.ones(GRID.shape, bool)


def centre_of(i, j):
    return np.array([[-2 + (i + 0.5) * 0.2, -2 + (j + 0.5) * 0.2, 0.1, 0.5, 0.5, 0.5]], np.float32)


def cell_of(point):
    return (int(math.floor((point[0] + 2) / 0.2)), int(math.floor((point[1] + 2) / 0.2)))


def test_rotation_by_90_deg_maps_a_labelled_cell_and_its_point_alike():
    # By hand: yaw +90 deg sends (x, y) to (-y, x). Cell (3, 5), centre (-1.3, -0.9),
    # goes to (0.9, -1.3): i = floor(2.9 / 0.2) = 14, j = floor(0.7 / 0.2) = 3.
    label, mask = one_labelled_cell(3, 5)
    moved_label, moved_mask = move_bev(label, mask, GRID, math.pi / 2, np.zeros(2))
    assert np.argwhere(moved_label > 0).tolist() == [[14, 3]]
    assert moved_label[14, 3] == pytest.approx(0.7)
    assert moved_mask.all()  # a square grid centred on the origin rotates onto itself
    point = move_points(centre_of(3, 5), math.pi / 2, np.zeros(2))[0]
    np.testing.assert_allclose(point[:3], [0.9, -1.3, 0.1], atol=1e-6)
    assert cell_of(point) == (14, 3)
    np.testing.assert_array_equal(point[3:], [0.5, 0.5, 0.5])  # colour rides along


def test_translation_shifts_cells_and_unlabels_those_shifted_in():
    # t = (+0.4, -0.2) m = (+2, -1) cells: (3, 5) -> (5, 4).
    label, mask = one_labelled_cell(3, 5)
    moved_label, moved_mask = move_bev(label, mask, GRID, 0.0, np.array([0.4, -0.2]))
    assert np.argwhere(moved_label > 0).tolist() == [[5, 4]]
    assert cell_of(move_points(centre_of(3, 5), 0.0, np.array([0.4, -0.2]))[0]) == (5, 4)
    assert not moved_mask[:2, :].any()  # rows 0, 1 come from x < x_min
    assert not moved_mask[:, -1].any()  # the last column comes from y > y_max
    assert moved_mask[2:, :-1].all()
    assert (moved_label[~moved_mask] == 0).all()


def test_cells_rotated_in_from_outside_are_unlabelled():
    label, mask = np.full(GRID.shape, 0.5, np.float32), np.ones(GRID.shape, bool)
    moved_label, moved_mask = move_bev(label, mask, GRID, math.radians(45), np.zeros(2))
    # Corner (0, 0) at (-1.9, -1.9) comes from R(-45 deg) of it: (-2.69, 0.0), outside.
    for corner in [(0, 0), (0, 19), (19, 0), (19, 19)]:
        assert not moved_mask[corner] and moved_label[corner] == 0
    assert moved_mask[10, 10] and moved_label[10, 10] == 0.5
    # A masked-out source stays masked out after the move.
    mask[10, 10] = False
    assert not move_bev(label, mask, GRID, 0.0, np.zeros(2))[1][10, 10]


def test_noise_has_the_configured_sigma_and_flags_the_image():
    rng = np.random.default_rng(0)
    points = np.zeros((20000, 6), np.float32)
    image = np.full((64, 64, 3), 0.5, np.float32)
    label, mask = one_labelled_cell()
    config = dataclasses.replace(NO_AUGMENT, point_noise_std_m=0.05, image_noise_std=0.1)
    out = augment_frame(points, image, label, mask, GRID, config, rng)
    assert np.std(out.points[:, :3]) == pytest.approx(0.05, rel=0.03)
    assert np.abs(out.points[:, 3:]).max() == 0  # colours untouched
    assert np.std(out.image) == pytest.approx(0.1, rel=0.03)
    assert out.image_augmented
    np.testing.assert_array_equal(out.label, label)  # no motion asked for

    clean = augment_frame(
        points,
        image,
        label,
        mask,
        GRID,
        dataclasses.replace(NO_AUGMENT, image_noise_std=0.1, image_noise_prob=0.0),
        rng,
    )
    assert not clean.image_augmented
    np.testing.assert_array_equal(clean.image, image)


def test_same_generator_state_same_augmentation():
    config = dataclasses.replace(NO_AUGMENT, rotation_max_deg=30, translation_max_m=0.5, point_noise_std_m=0.01)
    points = np.random.default_rng(1).uniform(-2, 2, (100, 6)).astype(np.float32)
    label, mask = one_labelled_cell()
    image = np.zeros((4, 4, 3), np.float32)
    a = augment_frame(points, image, label, mask, GRID, config, np.random.default_rng((7, 0, 3)))
    b = augment_frame(points, image, label, mask, GRID, config, np.random.default_rng((7, 0, 3)))
    c = augment_frame(points, image, label, mask, GRID, config, np.random.default_rng((7, 1, 3)))
    np.testing.assert_array_equal(a.points, b.points)
    np.testing.assert_array_equal(a.mask, b.mask)
    assert not np.array_equal(a.points, c.points)


def test_unknown_augment_keys_are_refused():
    with pytest.raises(ValueError, match=r"^train\.augment\.rotation_deg: Key 'rotation_deg' not in 'AugmentConfig'$"):
        to_typed({"rotation_deg": 5}, AugmentConfig, "train.augment")
