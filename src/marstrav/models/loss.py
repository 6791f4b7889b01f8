"""Training objective: L = L_Huber + L_Smooth (paper, "Supervision and Loss Functions").

Costmaps are (B, H, W); rows i run along the first grid axis, so the paper's
"C_{i+1,j} - C_{i,j}" is a difference between neighbouring rows.
"""

from __future__ import annotations

from typing import NamedTuple

import torch
from torch import nn


def huber_loss(
    predicted: torch.Tensor, label: torch.Tensor, label_mask: torch.Tensor, delta: float = 0.1
) -> torch.Tensor:
    """Paper's Huber loss, mean over labelled cells:

        0.5 (C^_ij - C_ij)^2             if |C^_ij - C_ij| < delta,
        delta (|C^_ij - C_ij| - 0.5 delta)  otherwise.

    Only cells with ``label_mask`` True enter, by indexing, so unlabelled cells give
    neither loss nor gradient, even where their label is NaN. The mean pools all
    labelled cells of the batch; with none the loss is 0 with zero gradient.

    delta = 0.1 (the paper does not state it): labels live on [0, 1] and the paper's
    MAE is about 0.08, so typical residuals fall in the quadratic (MSE-like) zone,
    while the larger ones (IMU label noise, interpolation artefacts at the label
    support's edge) get the linear, bounded-gradient treatment. torch's default of 1.0
    would make the loss plain MSE on this range.
    """
    residual = predicted[label_mask] - label[label_mask]
    magnitude = residual.abs()
    per_cell = torch.where(magnitude < delta, 0.5 * residual.square(), delta * (magnitude - 0.5 * delta))
    return per_cell.sum() / max(per_cell.numel(), 1)


def smoothness_loss(
    predicted: torch.Tensor, lambda_s: float = 0.1, cell_mask: torch.Tensor | None = None
) -> torch.Tensor:
    """Paper's smoothness regulariser over the predicted map C^ (B, H, W):

        lambda_s * ( 1/((H-1)W) sum_{i<H, j<=W} |C^_{i+1,j} - C^_{i,j}|
                   + 1/(H(W-1)) sum_{i<=H, j<W} |C^_{i,j+1} - C^_{i,j}| ),

    averaged over the frames of the batch. With ``cell_mask`` (B, H, W) given, only
    neighbour pairs whose two cells are both True count, and each sum is divided by
    the number of such pairs instead (the masked variant; not the paper's).
    A direction with no pairs (H = 1 or W = 1, or nothing masked in) contributes 0.
    """
    vertical = (predicted[:, 1:, :] - predicted[:, :-1, :]).abs()
    horizontal = (predicted[:, :, 1:] - predicted[:, :, :-1]).abs()
    if cell_mask is None:
        return lambda_s * (_mean_or_zero(vertical) + _mean_or_zero(horizontal))
    vertical_pairs = cell_mask[:, 1:, :] & cell_mask[:, :-1, :]
    horizontal_pairs = cell_mask[:, :, 1:] & cell_mask[:, :, :-1]
    return lambda_s * (_mean_or_zero(vertical[vertical_pairs]) + _mean_or_zero(horizontal[horizontal_pairs]))


def _mean_or_zero(values: torch.Tensor) -> torch.Tensor:
    return values.sum() / max(values.numel(), 1)


class CostmapLossTerms(NamedTuple):
    total: torch.Tensor
    huber: torch.Tensor
    smoothness: torch.Tensor


class CostmapLoss(nn.Module):
    """L = L_Huber (labelled cells) + L_Smooth (whole map, or labelled pairs if
    ``smooth_masked``). forward(predicted, label, label_mask) -> CostmapLossTerms."""

    def __init__(self, delta: float = 0.1, lambda_s: float = 0.1, smooth_masked: bool = False) -> None:
        super().__init__()
        if delta <= 0:
            raise ValueError(f"Huber delta must be > 0, got {delta}")
        self.delta = delta
        self.lambda_s = lambda_s
        self.smooth_masked = smooth_masked

    def forward(self, predicted: torch.Tensor, label: torch.Tensor, label_mask: torch.Tensor) -> CostmapLossTerms:
        if predicted.shape != label.shape or predicted.shape != label_mask.shape:
            raise ValueError(
                f"costmap loss: predicted {tuple(predicted.shape)}, label {tuple(label.shape)} "
                f"and mask {tuple(label_mask.shape)} must have the same (B, H, W) shape"
            )
        label_mask = label_mask.bool()
        huber = huber_loss(predicted, label, label_mask, self.delta)
        smooth = smoothness_loss(predicted, self.lambda_s, label_mask if self.smooth_masked else None)
        return CostmapLossTerms(huber + smooth, huber, smooth)
