"""BEV backbone: torchvision ResNet on the pillar pseudo-image, then an FPN (p1..p4).

Paper, "Point Cloud Encoding": F_bev = {p1, p2, p3, p4} from a ResNet-50 + FPN. The
depth is configurable (18/34/50); the paper uses 50. Weights are always random
(``weights=None``): ImageNet filters do not fit a pillar pseudo-image and nothing is
ever downloaded.
"""

from __future__ import annotations

from collections import OrderedDict

import torch
from torch import nn
from torchvision import models
from torchvision.ops import FeaturePyramidNetwork

_RESNETS = {18: models.resnet18, 34: models.resnet34, 50: models.resnet50}
_LEVELS = ("layer1", "layer2", "layer3", "layer4")


class ResNetFpnBackbone(nn.Module):
    """ResNet-{18,34,50} whose first convolution takes ``in_channels``, plus an FPN.

    forward: (B, in_channels, H', W') -> (p1, p2, p3, p4), each (B, fpn_channels, h_k, w_k)
    at strides 4, 8, 16, 32 of the input (the standard ResNet stem).
    """

    def __init__(self, in_channels: int, depth: int = 18, fpn_channels: int = 128) -> None:
        super().__init__()
        if depth not in _RESNETS:
            raise ValueError(f"backbone depth must be one of {sorted(_RESNETS)}, got {depth}")
        resnet = _RESNETS[depth](weights=None)
        stem_conv = resnet.conv1
        resnet.conv1 = nn.Conv2d(
            in_channels,
            stem_conv.out_channels,
            kernel_size=stem_conv.kernel_size,
            stride=stem_conv.stride,
            padding=stem_conv.padding,
            bias=False,
        )
        nn.init.kaiming_normal_(resnet.conv1.weight, mode="fan_out", nonlinearity="relu")
        self.stem = nn.Sequential(resnet.conv1, resnet.bn1, resnet.relu, resnet.maxpool)
        self.stages = nn.ModuleList(getattr(resnet, name) for name in _LEVELS)
        self.level_channels = tuple(_stage_out_channels(stage) for stage in self.stages)
        self.fpn = FeaturePyramidNetwork(list(self.level_channels), fpn_channels)
        self.in_channels = in_channels
        self.out_channels = fpn_channels
        self.strides = (4, 8, 16, 32)

    def forward(self, pseudo_image: torch.Tensor) -> tuple[torch.Tensor, ...]:
        x = self.stem(pseudo_image)
        levels = OrderedDict()
        for index, stage in enumerate(self.stages, start=1):
            x = stage(x)
            levels[f"p{index}"] = x
        return tuple(self.fpn(levels).values())


def _stage_out_channels(stage: nn.Sequential) -> int:
    """Output channels of a ResNet stage, read from its last block's final BN."""
    last_block = stage[-1]
    final_norm = last_block.bn3 if hasattr(last_block, "bn3") else last_block.bn2
    return final_norm.num_features
