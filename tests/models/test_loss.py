"""Huber (labelled cells) and smoothness against numbers worked by hand."""

import math

import pytest
import torch
from torch.nn import functional as F

from marstrav.models.loss import CostmapLoss, huber_loss, smoothness_loss

torch.set_num_threads(2)

# One 2 x 3 frame (float64 so the hand numbers compare tightly).
PREDICTED = torch.tensor([[[0.0, 0.5, 0.2], [1.0, 0.3, 0.35]]], dtype=torch.float64)
LABEL = torch.tensor([[[0.05, 0.2, 0.2], [0.7, 0.4, 0.0]]], dtype=torch.float64)
MASK = torch.tensor([[[True, True, True], [True, False, True]]])


def test_huber_by_hand():
    # Residuals on labelled cells: -0.05, 0.3, 0, 0.3, 0.35 (delta = 0.1):
    # 0.5 * 0.05^2 = 0.00125; 0.1 * (0.3 - 0.05) = 0.025; 0; 0.025; 0.1 * (0.35 - 0.05) = 0.03.
    # Mean over 5 labelled cells: 0.08125 / 5 = 0.01625.
    loss = huber_loss(PREDICTED, LABEL, MASK, delta=0.1)
    assert loss.item() == pytest.approx(0.01625, abs=1e-15)


def test_huber_matches_torch_on_random_maps():
    torch.manual_seed(0)
    predicted, label = torch.rand(2, 2, 6, 5, dtype=torch.float64)
    mask = torch.ones_like(predicted, dtype=torch.bool)
    expected = F.huber_loss(predicted, label, delta=0.1)
    torch.testing.assert_close(huber_loss(predicted, label, mask, delta=0.1), expected)


def test_masked_cells_give_neither_loss_nor_gradient():
    predicted = PREDICTED.clone().requires_grad_()
    label = LABEL.clone()
    label[0, 1, 1] = float("nan")  # unlabelled cells may hold anything
    loss = huber_loss(predicted, label, MASK, delta=0.1)
    assert loss.item() == pytest.approx(0.01625, abs=1e-15)
    loss.backward()
    assert predicted.grad[0, 1, 1].item() == 0.0
    # Labelled cells: d/dC^ = residual / 5 (quadratic) or +-delta / 5 (linear).
    expected = torch.tensor([[[-0.05, 0.1, 0.0], [0.1, 0.0, 0.1]]], dtype=torch.float64) / 5
    torch.testing.assert_close(predicted.grad, expected)


def test_a_batch_without_labelled_cells_gives_zero_loss_and_gradient():
    predicted = PREDICTED.clone().requires_grad_()
    loss = huber_loss(predicted, LABEL, torch.zeros_like(MASK), delta=0.1)
    assert loss.item() == 0.0
    loss.backward()
    assert torch.equal(predicted.grad, torch.zeros_like(predicted))


def test_smoothness_by_hand():
    # Vertical |C[i+1, j] - C[i, j]|: 1, 0.2, 0.15 -> mean over (H-1) W = 3: 0.45.
    # Horizontal: 0.5, 0.3, 0.7, 0.05 -> mean over H (W-1) = 4: 0.3875.
    # lambda_s * (0.45 + 0.3875) = 0.08375.
    assert smoothness_loss(PREDICTED, lambda_s=0.1).item() == pytest.approx(0.08375, abs=1e-15)


def test_smoothness_averages_the_frames_of_a_batch():
    batch = torch.cat([PREDICTED, torch.zeros_like(PREDICTED)])
    assert smoothness_loss(batch, lambda_s=0.1).item() == pytest.approx(0.08375 / 2, abs=1e-15)


def test_masked_smoothness_by_hand():
    # Vertical pairs with both cells labelled: columns 0 and 2 -> (1 + 0.15) / 2 = 0.575.
    # Horizontal: row 0 both pairs, row 1 none -> (0.5 + 0.3) / 2 = 0.4.
    # 0.1 * 0.975 = 0.0975.
    loss = smoothness_loss(PREDICTED, lambda_s=0.1, cell_mask=MASK)
    assert loss.item() == pytest.approx(0.0975, abs=1e-15)


def test_smoothness_of_a_single_row_has_no_vertical_term():
    row = torch.tensor([[[0.0, 1.0, 0.5]]])
    assert smoothness_loss(row, lambda_s=1.0).item() == pytest.approx(0.75)
    empty_mask = torch.zeros_like(row, dtype=torch.bool)
    assert smoothness_loss(row, lambda_s=1.0, cell_mask=empty_mask).item() == 0.0


def test_total_loss_is_huber_plus_smoothness():
    loss = CostmapLoss(delta=0.1, lambda_s=0.1)
    terms = loss(PREDICTED, LABEL, MASK)
    assert terms.huber.item() == pytest.approx(0.01625, abs=1e-15)
    assert terms.smoothness.item() == pytest.approx(0.08375, abs=1e-15)
    assert terms.total.item() == pytest.approx(0.1, abs=1e-15)
    masked = CostmapLoss(delta=0.1, lambda_s=0.1, smooth_masked=True)(PREDICTED, LABEL, MASK)
    assert masked.total.item() == pytest.approx(0.01625 + 0.0975, abs=1e-15)


def test_empty_mask_total_is_finite_and_only_smoothness():
    predicted = PREDICTED.clone().requires_grad_()
    terms = CostmapLoss()(predicted, LABEL, torch.zeros_like(MASK))
    terms.total.backward()
    assert terms.huber.item() == 0.0 and math.isfinite(terms.total.item())
    assert torch.isfinite(predicted.grad).all()


def test_shape_mismatch_and_bad_delta_are_refused():
    with pytest.raises(ValueError, match="same"):
        CostmapLoss()(PREDICTED, LABEL[:, :1], MASK)
    with pytest.raises(ValueError, match="delta"):
        CostmapLoss(delta=0.0)
