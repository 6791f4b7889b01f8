"""Costmap prediction head.

Paper, "Prediction Head": two convolutions (to 64 channels + ReLU, then to 1), a
sigmoid into [0, 1], and bilinear upsampling to the BEV grid: C^ in R^{H' x W'}.

The paper does not say which FPN level feeds the head. Every level is upsampled to p1's
size and summed, so the FiLM-modulated p3 and p4 reach the output. Kernel sizes (the
paper is silent): 3x3 for the first convolution (spatial context), 1x1 for the second.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import torch
from torch import nn
from torch.nn import functional as F


class CostmapHead(nn.Module):
    """forward((p1, .., pL)) -> costmap (B, H', W') in [0, 1]."""

    def __init__(self, in_channels: int, output_shape: tuple[int, int], hidden_channels: int = 64) -> None:
        super().__init__()
        self.output_shape = (int(output_shape[0]), int(output_shape[1]))
        self.reduce = nn.Conv2d(in_channels, hidden_channels, kernel_size=3, padding=1)
        self.predict = nn.Conv2d(hidden_channels, 1, kernel_size=1)

    def start_at(self, cost: float) -> None:
        """Makes the head output `cost` everywhere: zero output weights, bias logit(cost).

        Training calls it with the train split's mean label, so the untrained network
        is the constant predictor (not sigmoid(~0) = 0.5) and the first steps learn
        structure instead of the offset. The hidden layer keeps its random init, so
        gradients reach it from the second step on.
        """
        p = min(max(float(cost), 1e-6), 1.0 - 1e-6)  # logit is infinite at 0 and 1
        with torch.no_grad():
            self.predict.weight.zero_()
            self.predict.bias.fill_(math.log(p / (1.0 - p)))

    def forward(self, features: Sequence[torch.Tensor]) -> torch.Tensor:
        merged = merge_pyramid(features)
        logits = self.predict(F.relu(self.reduce(merged)))
        # Sigmoid before upsampling (the paper's order); bilinear weights are convex,
        # so the upsampled map stays in [0, 1].
        costmap = torch.sigmoid(logits)
        costmap = F.interpolate(costmap, size=self.output_shape, mode="bilinear", align_corners=False)
        return costmap.squeeze(1)


def merge_pyramid(features: Sequence[torch.Tensor]) -> torch.Tensor:
    """Sum of all levels, each bilinearly upsampled to the finest level's size."""
    finest = features[0]
    merged = finest
    for level in features[1:]:
        merged = merged + F.interpolate(level, size=finest.shape[-2:], mode="bilinear", align_corners=False)
    return merged
