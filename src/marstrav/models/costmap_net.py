"""The costmap network f = n o g (paper, "Problem Setup" and "Costmap Prediction Model").

Stages, in order, each built from the size the previous one reports:
    vfe (PointPillars) -> scatter (BEV pseudo-image) -> backbone (ResNet + FPN, p1..p4)
    -> film (the frozen image encoder's CLS embedding modulates p3, p4) -> head (costmap in [0, 1]).

Variants (constructor arguments):
- ``use_color=False`` (no_color): points carry x, y, z only; encoder and FiLM stay.
- ``use_image_encoder=False`` (no_image_encoder): no image encoder, no FiLM; the raw point
  colours are the only image information.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import torch
from torch import nn

from marstrav.models.backbone import ResNetFpnBackbone
from marstrav.models.film import FiLM
from marstrav.models.head import CostmapHead
from marstrav.models.image_encoder import DinoV3ImageEncoder, FrozenImageEncoder
from marstrav.models.pillars import BevGrid, PillarFeatureNet, PillarScatter

POINT_FIELDS = 6  # x, y, z [m] in base_link; r, g, b in [0, 1]


class CostmapNet(nn.Module):
    """forward(points, point_valid, image=None, image_embedding=None) -> (B, H', W').

    points (B, N, 6) float: x, y, z in metres (base_link) and r, g, b in [0, 1]
    (colour columns are ignored when ``use_color`` is False).
    point_valid (B, N) bool: False marks padding (and points to ignore).
    image (B, 3, H, W) float RGB in [0, 1], or None.
    image_embedding (B, d) float, or None: a precomputed ``encode_image`` of the clean
    image, used instead of running the encoder. With the image encoder on, give
    exactly one of the two (a corrupted image must be encoded afresh); with it off,
    both are ignored.
    Returns the costmap (B, H', W') in [0, 1] on the grid of ``grid`` (row i along x).
    """

    stage_names = ("vfe", "scatter", "backbone", "film", "head")

    def __init__(
        self,
        grid: BevGrid | Mapping[str, float],
        use_color: bool = True,
        use_image_encoder: bool = True,
        pillar_channels: int = 64,
        max_points_per_pillar: int = 32,
        max_pillars: int = 12000,
        backbone_depth: int = 18,
        fpn_channels: int = 128,
        film_levels: Sequence[int] = (3, 4),
        film_hidden_channels: int = 256,
        head_channels: int = 64,
        image_encoder: Mapping[str, Any] | FrozenImageEncoder | None = None,
    ) -> None:
        super().__init__()
        self.grid = grid if isinstance(grid, BevGrid) else BevGrid(**dict(grid))
        self.use_color = use_color
        self.use_image_encoder = use_image_encoder

        self.vfe = PillarFeatureNet(self.grid, use_color, pillar_channels, max_points_per_pillar, max_pillars)
        self.scatter = PillarScatter(self.grid, self.vfe.out_channels)
        self.backbone = ResNetFpnBackbone(self.scatter.out_channels, backbone_depth, fpn_channels)
        level_channels = (self.backbone.out_channels,) * len(self.backbone.strides)
        if use_image_encoder:
            self.image_encoder = build_image_encoder(image_encoder)
            self.film = FiLM(self.image_encoder.embedding_dim, level_channels, film_levels, film_hidden_channels)
        else:
            self.image_encoder = None
            self.film = None
        self.head = CostmapHead(self.backbone.out_channels, self.grid.shape, head_channels)

    def stages(self) -> list[tuple[str, nn.Module]]:
        """The stages in data-flow order (absent ones left out)."""
        return [(name, getattr(self, name)) for name in self.stage_names if getattr(self, name) is not None]

    @property
    def image_encoder_pretrained(self) -> bool | None:
        """True/False for a pretrained/random-init encoder; None without one (for tags)."""
        return None if self.image_encoder is None else self.image_encoder.pretrained

    def encode_image(self, image: torch.Tensor) -> torch.Tensor:
        """Frozen image-encoder CLS embedding (B, d) of an image (B, 3, H, W) in [0, 1]."""
        if self.image_encoder is None:
            raise RuntimeError("encode_image: this CostmapNet has no image encoder (use_image_encoder=False)")
        return self.image_encoder(image)

    def forward(
        self,
        points: torch.Tensor,
        point_valid: torch.Tensor,
        image: torch.Tensor | None = None,
        image_embedding: torch.Tensor | None = None,
    ) -> torch.Tensor:
        _check_points(points, point_valid)
        batch_size = points.shape[0]
        pillars = self.vfe(points, point_valid)
        pseudo_image = self.scatter(pillars, batch_size)
        features = self.backbone(pseudo_image)
        if self.film is not None:
            features = self.film(features, self._embedding(image, image_embedding, batch_size))
        return self.head(features)

    def _embedding(self, image, image_embedding, batch_size: int) -> torch.Tensor:
        if (image is None) == (image_embedding is None):
            raise ValueError("CostmapNet with an image encoder needs exactly one of image, image_embedding")
        embedding = self.encode_image(image) if image_embedding is None else image_embedding
        expected = (batch_size, self.image_encoder.embedding_dim)
        if tuple(embedding.shape) != expected:
            raise ValueError(f"image embedding has shape {tuple(embedding.shape)}, expected {expected}")
        return embedding


def build_image_encoder(config: Mapping[str, Any] | FrozenImageEncoder | None) -> FrozenImageEncoder:
    """An encoder from its config (conf/image_encoder: `_target_` and its arguments), or as
    given. A mapping without `_target_` means DinoV3ImageEncoder's arguments."""
    if isinstance(config, FrozenImageEncoder):
        return config
    config = dict(config or {})
    if "_target_" not in config:
        return DinoV3ImageEncoder(**config)
    from hydra.errors import InstantiationException
    from hydra.utils import instantiate

    try:
        return instantiate(config)
    except InstantiationException as error:  # one wrapper, not two: the model's own says where
        if error.__cause__ is None:
            raise
        raise error.__cause__ from None


def _check_points(points: torch.Tensor, point_valid: torch.Tensor) -> None:
    if points.ndim != 3 or points.shape[-1] != POINT_FIELDS:
        raise ValueError(f"points must be (B, N, {POINT_FIELDS}) x,y,z,r,g,b; got {tuple(points.shape)}")
    if point_valid.shape != points.shape[:2] or point_valid.dtype != torch.bool:
        raise ValueError(
            f"point_valid must be a bool (B, N) = {tuple(points.shape[:2])} mask; "
            f"got {tuple(point_valid.shape)} {point_valid.dtype}"
        )
