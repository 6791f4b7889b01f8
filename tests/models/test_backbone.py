"""ResNet + FPN backbone: first conv takes the pseudo-image, p1..p4 at strides 4..32."""

import pytest
import torch
from torchvision.ops import FeaturePyramidNetwork

from marstrav.models.backbone import ResNetFpnBackbone

torch.set_num_threads(2)


@pytest.mark.parametrize(
    ("depth", "level_channels"),
    [(18, (64, 128, 256, 512)), (34, (64, 128, 256, 512)), (50, (256, 512, 1024, 2048))],
)
def test_level_channels_are_read_from_the_resnet(depth, level_channels):
    backbone = ResNetFpnBackbone(in_channels=7, depth=depth, fpn_channels=32)
    assert backbone.level_channels == level_channels
    assert [block[0].in_channels for block in backbone.fpn.inner_blocks] == list(level_channels)
    assert backbone.stem[0].in_channels == 7
    assert isinstance(backbone.fpn, FeaturePyramidNetwork)


def test_pyramid_shapes_for_a_64_cell_grid():
    backbone = ResNetFpnBackbone(in_channels=5, depth=18, fpn_channels=16).eval()
    with torch.no_grad():
        p1, p2, p3, p4 = backbone(torch.rand(2, 5, 64, 48))
    # Strides 4, 8, 16, 32 of 64 x 48.
    assert p1.shape == (2, 16, 16, 12)
    assert p2.shape == (2, 16, 8, 6)
    assert p3.shape == (2, 16, 4, 3)
    assert p4.shape == (2, 16, 2, 2)  # ceil(3 / 2) = 2: ResNet pads odd sizes
    assert backbone.out_channels == 16 and backbone.strides == (4, 8, 16, 32)


def test_resnet50_stage_depths_are_the_papers():
    backbone = ResNetFpnBackbone(in_channels=64, depth=50, fpn_channels=32)
    assert [len(stage) for stage in backbone.stages] == [3, 4, 6, 3]
    assert ResNetFpnBackbone(in_channels=64, depth=18).stages[0][0].__class__.__name__ == "BasicBlock"


def test_unknown_depth_is_refused():
    with pytest.raises(ValueError, match="depth"):
        ResNetFpnBackbone(in_channels=4, depth=101)
