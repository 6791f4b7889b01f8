"""FiLM fusion of the image embedding into the BEV features (Perez et al. 2018).

Paper, "Image-Point Cloud Feature Fusion":
    F~_bev = gamma(F_I) * F_bev + beta(F_I), applied to p3 and p4 only.

gamma = 1 + MLP output and the MLP's last layer starts at zero, so at initialisation
gamma = 1, beta = 0 and the network is exactly the unmodulated one.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
from torch import nn


class FiLM(nn.Module):
    """Maps an image embedding (B, d) to per-channel (gamma, beta) for chosen FPN levels.

    ``modulated_levels`` names FPN levels 1-based as in the paper (3, 4 = p3, p4).
    forward((p1, .., p4), embedding) -> (p1, .., p4) with the chosen levels modulated;
    the others are returned unchanged (the same tensors).
    """

    def __init__(
        self,
        embedding_dim: int,
        level_channels: Sequence[int],
        modulated_levels: Sequence[int] = (3, 4),
        hidden_channels: int = 256,
    ) -> None:
        super().__init__()
        levels = tuple(int(level) for level in modulated_levels)
        if not levels or any(not 1 <= level <= len(level_channels) for level in levels):
            raise ValueError(f"FiLM: modulated_levels {levels} must name levels 1..{len(level_channels)}")
        self.modulated_levels = levels
        self.level_channels = tuple(level_channels)
        self._split = [2 * self.level_channels[level - 1] for level in levels]
        self.mlp = nn.Sequential(
            nn.Linear(embedding_dim, hidden_channels),
            nn.ReLU(inplace=True),
            nn.Linear(hidden_channels, sum(self._split)),
        )
        nn.init.zeros_(self.mlp[-1].weight)
        nn.init.zeros_(self.mlp[-1].bias)
        self.out_channels = self.level_channels

    def forward(self, features: Sequence[torch.Tensor], embedding: torch.Tensor) -> tuple[torch.Tensor, ...]:
        modulated = list(features)
        chunks = self.mlp(embedding).split(self._split, dim=1)
        for level, params in zip(self.modulated_levels, chunks):
            delta_gamma, beta = params.unsqueeze(-1).unsqueeze(-1).chunk(2, dim=1)
            modulated[level - 1] = (1.0 + delta_gamma) * features[level - 1] + beta
        return tuple(modulated)
