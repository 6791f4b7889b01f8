"""Head: all FPN levels merged at p1's size, conv 64 + ReLU, conv 1, sigmoid, bilinear."""

import math

import pytest
import torch

from marstrav.models.head import CostmapHead, merge_pyramid

torch.set_num_threads(2)


def test_merge_upsamples_every_level_bilinearly_and_sums():
    p1 = torch.ones(1, 1, 4, 4)
    p2 = torch.tensor([[0.0, 1.0], [2.0, 3.0]]).view(1, 1, 2, 2)
    merged = merge_pyramid((p1, p2))
    # Half-pixel bilinear 2 -> 4: sample positions -0.25, 0.25, 0.75, 1.25, clamped to
    # weights 0, 0.25, 0.75, 1; p2 is 2 * row + column, so up = 2 * w_row + w_col.
    weights = torch.tensor([0.0, 0.25, 0.75, 1.0])
    expected = 1.0 + 2.0 * weights.view(4, 1) + weights.view(1, 4)
    torch.testing.assert_close(merged[0, 0], expected)


def test_output_is_the_sigmoid_of_the_bias_when_weights_are_zero():
    head = CostmapHead(in_channels=3, output_shape=(10, 7))
    with torch.no_grad():
        head.predict.weight.zero_()
        head.predict.bias.fill_(math.log(3.0))  # sigmoid(log 3) = 0.75
    features = tuple(torch.randn(2, 3, s, s) for s in (4, 2, 1, 1))
    costmap = head(features)
    assert costmap.shape == (2, 10, 7)
    torch.testing.assert_close(costmap, torch.full((2, 10, 7), 0.75))


def test_costmap_in_unit_range_at_grid_size_and_every_level_reaches_it():
    torch.manual_seed(0)
    head = CostmapHead(in_channels=8, output_shape=(50, 37))
    assert head.reduce.out_channels == 64 and head.predict.out_channels == 1
    features = [torch.randn(1, 8, s, s, requires_grad=True) * 10 for s in (13, 7, 4, 2)]
    for level in features:
        level.retain_grad()
    costmap = head(features)
    assert costmap.shape == (1, 50, 37)
    assert costmap.min() >= 0.0 and costmap.max() <= 1.0
    costmap.sum().backward()
    assert all(level.grad.abs().sum() > 0 for level in features)


def test_start_at_the_train_mean_zeroes_the_output_weights_and_sets_the_logit_bias():
    torch.manual_seed(0)
    head = CostmapHead(in_channels=8, output_shape=(12, 9))
    reduce_before = head.reduce.weight.clone()
    head.start_at(0.25)
    # logit(0.25) = log(0.25 / 0.75) = -log 3 = -1.0986
    assert head.predict.bias.item() == pytest.approx(-1.0986123, abs=1e-6)
    assert not head.predict.weight.any()
    assert torch.equal(head.reduce.weight, reduce_before)  # the hidden layer keeps its random init
    features = [torch.randn(3, 8, s, s) * 10 for s in (6, 3, 2, 1)]
    torch.testing.assert_close(head(features), torch.full((3, 12, 9), 0.25))
    head.start_at(0.0)  # a split labelled all zero: a finite bias, output ~0
    assert math.isfinite(head.predict.bias.item()) and head(features).max() < 1e-5
