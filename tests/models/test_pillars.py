"""PointPillars: grouping, augmented features, PointNet max, scatter (hand-worked clouds)."""

import pytest
import torch

from marstrav.models.pillars import BevGrid, PillarFeatureNet, PillarScatter, point_feature_channels

torch.set_num_threads(2)

# 2 x 2 cells of 1 m: x in [0, 2), y in [0, 2), z in [-1, 1).
GRID = BevGrid(x_min_m=0.0, x_max_m=2.0, y_min_m=0.0, y_max_m=2.0, z_min_m=-1.0, z_max_m=1.0, cell_size_m=1.0)


def cloud(rows, valid=None):
    points = torch.tensor([rows], dtype=torch.float64)
    if valid is None:
        valid = torch.ones(points.shape[:2], dtype=torch.bool)
    else:
        valid = torch.tensor([valid])
    return points, valid


def identity_vfe(grid=GRID, use_color=True, **kwargs):
    """A VFE whose PointNet passes features through: linear = [I; -I], BN = identity.

    ReLU then keeps x in the first half of channels and -x in the second, so the
    pillar max is checkable by hand.
    """
    d = point_feature_channels(use_color)
    vfe = PillarFeatureNet(grid, use_color, out_channels=2 * d, **kwargs).double().eval()
    with torch.no_grad():
        vfe.linear.weight.copy_(torch.cat([torch.eye(d), -torch.eye(d)]))
        vfe.norm.eps = 0.0
        vfe.input_norm.eps = 0.0
    return vfe


def test_grid_shape_is_derived_from_extent_and_cell_size():
    grid = BevGrid(-2.0, 18.0, -10.0, 10.0, -3.0, 3.0, 0.2)
    assert grid.shape == (100, 100)
    with pytest.raises(ValueError, match="whole number"):
        BevGrid(0.0, 1.0, 0.0, 1.0, -1.0, 1.0, 0.3)
    with pytest.raises(ValueError, match="x_max_m"):
        BevGrid(1.0, 0.0, 0.0, 1.0, -1.0, 1.0, 0.5)


def test_two_points_in_one_pillar_offsets_to_mean_and_centre():
    # Both in cell i = 0 (x in [0, 1)), j = 1 (y in [1, 2)); mean (0.4, 1.6, -0.1),
    # pillar centre (0.5, 1.5).
    points, valid = cloud([[0.2, 1.4, 0.1, 0.5, 0.2, 0.1], [0.6, 1.8, -0.3, 0.9, 0.8, 0.7]])
    grouped = PillarFeatureNet(GRID).double().point_features(points, valid)
    expected = torch.tensor(
        [
            # x    y    z     r    g    b    x-mx  y-my  z-mz  x-xc  y-yc
            [0.2, 1.4, 0.1, 0.5, 0.2, 0.1, -0.2, -0.2, 0.2, -0.3, -0.1],
            [0.6, 1.8, -0.3, 0.9, 0.8, 0.7, 0.2, 0.2, -0.2, 0.1, 0.3],
        ],
        dtype=torch.float64,
    )
    torch.testing.assert_close(grouped.features, expected)
    assert grouped.pillar_of_point.tolist() == [0, 0]
    assert grouped.flat_cell_index.tolist() == [0 * 2 + 1]  # b * 4 + i * W' + j


def test_no_color_drops_rgb_from_the_features():
    points, valid = cloud([[0.2, 1.4, 0.1, 0.5, 0.2, 0.1], [0.6, 1.8, -0.3, 0.9, 0.8, 0.7]])
    vfe = PillarFeatureNet(GRID, use_color=False).double()
    features = vfe.point_features(points, valid).features
    assert vfe.in_channels == 8 and features.shape == (2, 8)
    torch.testing.assert_close(
        features[0], torch.tensor([0.2, 1.4, 0.1, -0.2, -0.2, 0.2, -0.3, -0.1], dtype=torch.float64)
    )


def test_pillar_max_and_scatter_location():
    # Frame 0: the two points above in cell (0, 1). Frame 1: one point in cell (1, 0).
    points = torch.tensor(
        [
            [[0.2, 1.4, 0.1, 0.5, 0.2, 0.1], [0.6, 1.8, -0.3, 0.9, 0.8, 0.7]],
            [[1.25, 0.5, 0.4, 0.3, 0.3, 0.3], [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]],
        ],
        dtype=torch.float64,
    )
    valid = torch.tensor([[True, True], [True, False]])
    vfe = identity_vfe()
    pillars = vfe(points, valid)
    image = PillarScatter(GRID, vfe.out_channels)(pillars, batch_size=2)
    assert image.shape == (2, 22, 2, 2)

    occupied = image.abs().sum(dim=1) > 0
    assert occupied.tolist() == [[[False, True], [False, False]], [[False, False], [True, False]]]
    # Max over the two points of relu(f) and relu(-f), channel by channel.
    first_half = image[0, :11, 0, 1]
    second_half = image[0, 11:, 0, 1]
    torch.testing.assert_close(
        first_half,
        torch.tensor([0.6, 1.8, 0.1, 0.9, 0.8, 0.7, 0.2, 0.2, 0.2, 0.1, 0.3], dtype=torch.float64),
    )
    torch.testing.assert_close(
        second_half,
        torch.tensor([0.0, 0.0, 0.3, 0.0, 0.0, 0.0, 0.2, 0.2, 0.2, 0.3, 0.1], dtype=torch.float64),
    )
    # Single point in frame 1, cell centre (1.5, 0.5): offsets to mean are zero.
    torch.testing.assert_close(
        image[1, :11, 1, 0],
        torch.tensor([1.25, 0.5, 0.4, 0.3, 0.3, 0.3, 0, 0, 0, 0, 0], dtype=torch.float64),
    )


@pytest.mark.parametrize("training", [False, True])
def test_padded_points_do_not_affect_the_output(training):
    torch.manual_seed(0)
    grid = BevGrid(0.0, 4.0, -2.0, 2.0, -1.0, 1.0, 0.5)
    real = torch.rand(2, 50, 6)
    real[..., 0] *= 4.0
    real[..., 1] = real[..., 1] * 4.0 - 2.0
    real[..., 2] -= 0.5
    padding = torch.full((2, 30, 6), 1.0) * torch.tensor([1.3, 0.2, 0.5, 9.0, 9.0, 9.0])
    padded = torch.cat([real, padding], dim=1)
    valid = torch.cat([torch.ones(2, 50, dtype=torch.bool), torch.zeros(2, 30, dtype=torch.bool)], dim=1)

    vfe = PillarFeatureNet(grid).train(training)
    scatter = PillarScatter(grid, vfe.out_channels)
    reference = scatter(vfe(real, torch.ones(2, 50, dtype=torch.bool)), 2)
    with_padding = scatter(vfe(padded, valid), 2)
    torch.testing.assert_close(with_padding, reference, rtol=0, atol=0)


@pytest.mark.parametrize("training", [False, True])
def test_empty_cloud_gives_a_zero_pseudo_image(training):
    points = torch.rand(2, 10, 6)
    valid = torch.zeros(2, 10, dtype=torch.bool)
    vfe = PillarFeatureNet(GRID).train(training)
    image = PillarScatter(GRID, vfe.out_channels)(vfe(points, valid), 2)
    assert image.shape == (2, 64, 2, 2)
    assert torch.equal(image, torch.zeros_like(image))


def test_points_outside_the_grid_or_nan_are_dropped():
    points, valid = cloud(
        [
            [0.5, 0.5, 0.0, 0, 0, 0],  # kept, cell (0, 0)
            [2.0, 0.5, 0.0, 0, 0, 0],  # x == x_max_m: outside (half-open)
            [0.5, -0.1, 0.0, 0, 0, 0],  # y < y_min_m
            [0.5, 0.5, 1.0, 0, 0, 0],  # z == z_max_m
            [float("nan"), 0.5, 0.0, 0, 0, 0],
            [1.0, 1.0, -1.0, 0, 0, 0],  # on the lower edges: cell (1, 1)
        ]
    )
    grouped = PillarFeatureNet(GRID).double().point_features(points, valid)
    assert grouped.flat_cell_index.tolist() == [0, 3]
    assert grouped.features[:, :3].tolist() == [[0.5, 0.5, 0.0], [1.0, 1.0, -1.0]]


def test_points_beyond_max_per_pillar_are_dropped_in_input_order():
    points, valid = cloud([[0.1, 0.1, 0.0, 0, 0, 0], [0.3, 0.3, 0.0, 0, 0, 0], [0.9, 0.9, 0.0, 0, 0, 0]])
    grouped = PillarFeatureNet(GRID, max_points_per_pillar=2).double().point_features(points, valid)
    # The third point is dropped; the mean (0.2, 0.2) comes from the first two only.
    assert grouped.features[:, 0].tolist() == [0.1, 0.3]
    torch.testing.assert_close(grouped.features[:, 6], torch.tensor([-0.1, 0.1], dtype=torch.float64))


def test_pillars_beyond_max_count_drop_the_least_populated_first():
    # Cell 0: 3 points, cell 1: 1 point, cell 2: 2 points, cell 3: 1 point.
    rows = [[0.5, 0.5, 0, 0, 0, 0]] * 3 + [[0.5, 1.5, 0, 0, 0, 0]] + [[1.5, 0.5, 0, 0, 0, 0]] * 2
    rows += [[1.5, 1.5, 0, 0, 0, 0]]
    points, valid = cloud(rows)
    two = PillarFeatureNet(GRID, max_pillars=2).double().point_features(points, valid)
    assert two.flat_cell_index.tolist() == [0, 2]
    three = PillarFeatureNet(GRID, max_pillars=3).double().point_features(points, valid)
    assert three.flat_cell_index.tolist() == [0, 1, 2]  # tie 1 vs 3: the lower cell stays
    # The cap is per frame: a second identical frame keeps its own pillars.
    both = PillarFeatureNet(GRID, max_pillars=2).double().point_features(points.repeat(2, 1, 1), valid.repeat(2, 1))
    assert both.flat_cell_index.tolist() == [0, 2, 4, 6]


def test_gradients_reach_the_pointnet():
    torch.manual_seed(1)
    points = torch.rand(2, 40, 6) * torch.tensor([2.0, 2.0, 1.0, 1, 1, 1])
    vfe = PillarFeatureNet(GRID, out_channels=8)
    image = PillarScatter(GRID, 8)(vfe(points, torch.ones(2, 40, dtype=torch.bool)), 2)
    image.sum().backward()
    assert vfe.linear.weight.grad.abs().sum() > 0


def test_colour_contrast_reaches_the_pointnet_at_the_scale_of_position():
    # Two terrain units 0.03 apart in red, spread over 20 m in x. Raw, red's spread
    # is ~1/400 of x's; standardised over the batch, each unit sits at red = -1 or +1
    # exactly (two equal-sized groups: mean 0.5, std 0.015), as x has unit spread.
    grid = BevGrid(-10.0, 10.0, -1.0, 1.0, -1.0, 1.0, 1.0)
    x = torch.linspace(-9.5, 9.5, 20, dtype=torch.float64)
    red = torch.tensor([0.485, 0.515], dtype=torch.float64).repeat(10)
    rows = torch.zeros(1, 20, 6, dtype=torch.float64)
    rows[0, :, 0], rows[0, :, 3] = x, red
    vfe = PillarFeatureNet(grid, out_channels=4).double().train()
    vfe.input_norm.eps = 1e-12  # training-mode batch norm needs a positive eps
    seen = {}
    vfe.input_norm.register_forward_hook(lambda module, args, out: seen.update(out=out))
    vfe(rows, torch.ones(1, 20, dtype=torch.bool))
    standardised = seen["out"]
    torch.testing.assert_close(standardised[:, 3], (red - 0.5) / 0.015)
    assert standardised[:, 0].std(unbiased=False).item() == pytest.approx(1.0)
