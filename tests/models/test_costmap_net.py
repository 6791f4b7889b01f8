"""CostmapNet end to end: configs, variants, image paths, empty clouds, paper shape."""

import math

import pytest
import torch
from hydra import compose, initialize_config_dir
from hydra.errors import InstantiationException
from hydra.utils import instantiate
from omegaconf import OmegaConf

import marstrav.config
from marstrav.models.costmap_net import CostmapNet
from marstrav.models.loss import CostmapLoss
from marstrav.models.variants import variant_config

torch.set_num_threads(2)

CONF_DIR = str(marstrav.config.CONF_DIR)
# 6.4 m x 6.4 m at 0.1 m: a 64 x 64 grid, small enough for CPU tests.
SMALL_GRID = ["bev.x_min_m=0.0", "bev.x_max_m=6.4", "bev.y_min_m=-3.2", "bev.y_max_m=3.2", "bev.cell_size_m=0.1"]
TINY_ENCODER = [
    "image_encoder.hidden_size=32",
    "image_encoder.num_hidden_layers=2",
    "image_encoder.num_attention_heads=2",
    "image_encoder.intermediate_size=64",
    "image_encoder.image_size_px=32",
    "model.fpn_channels=32",
]


def compose_config(variant, *overrides):
    """The variant's network config (conf/model with its conf/variants delta) and the loss."""
    with initialize_config_dir(config_dir=CONF_DIR, version_base="1.3"):
        cfg = compose(
            overrides=[
                "+model=default",
                "+variants=default",
                "+image_encoder=random",
                "+paths=default",
                "+bev=default",
                "+loss=default",
                *overrides,
            ]
        )
    return OmegaConf.merge(cfg, {"model": variant_config(cfg, variant)})


def build(variant="full", *overrides):
    return instantiate(compose_config(variant, *SMALL_GRID, *TINY_ENCODER, *overrides).model)


def random_cloud(batch=2, points=400, seed=0, x_max_m=6.4, y_half_m=3.2):
    generator = torch.Generator().manual_seed(seed)
    cloud = torch.rand(batch, points, 6, generator=generator)
    cloud[..., 0] *= x_max_m
    cloud[..., 1] = (cloud[..., 1] * 2 - 1) * y_half_m
    cloud[..., 2] = cloud[..., 2] * 0.6 - 0.3
    return cloud, torch.ones(batch, points, dtype=torch.bool)


def image(batch=2, seed=0):
    return torch.rand(batch, 3, 48, 64, generator=torch.Generator().manual_seed(seed))


def perturb_film(net, seed=0):
    generator = torch.Generator().manual_seed(seed)
    with torch.no_grad():
        for parameter in net.film.mlp[-1].parameters():
            parameter.copy_(torch.randn(parameter.shape, generator=generator))


@pytest.mark.parametrize("variant", ["full", "no_color", "no_image_encoder"])
def test_default_configs_build_and_predict_on_the_grid(variant):
    net = build(variant).eval()
    assert isinstance(net, CostmapNet)
    assert net.grid.shape == (64, 64)
    assert len(net.backbone.stages[0]) == 2  # ResNet-18 in the CPU default
    points, valid = random_cloud()
    with torch.no_grad():
        costmap = net(points, valid, image=image())
    assert costmap.shape == (2, 64, 64)
    assert costmap.min() >= 0.0 and costmap.max() <= 1.0


def test_stages_are_ordered_and_sized_from_each_other():
    net = build("full")
    assert [name for name, _ in net.stages()] == ["vfe", "scatter", "backbone", "film", "head"]
    assert net.vfe.in_channels == 11 and net.scatter.out_channels == net.vfe.out_channels == 64
    assert net.backbone.stem[0].in_channels == 64
    assert net.film.level_channels == (32, 32, 32, 32) and net.film.modulated_levels == (3, 4)
    assert net.head.reduce.in_channels == 32 and net.head.output_shape == (64, 64)
    assert [name for name, _ in build("no_image_encoder").stages()] == ["vfe", "scatter", "backbone", "head"]


def test_no_color_ignores_colour_and_full_uses_it():
    points, valid = random_cloud()
    recoloured = points.clone()
    recoloured[..., 3:] = torch.rand_like(recoloured[..., 3:])
    embedding = torch.randn(2, 32)
    no_color = build("no_color").eval()
    assert no_color.vfe.in_channels == 8 and no_color.image_encoder is not None
    with torch.no_grad():
        assert torch.equal(
            no_color(points, valid, image_embedding=embedding),
            no_color(recoloured, valid, image_embedding=embedding),
        )
        full = build("full").eval()
        assert not torch.equal(
            full(points, valid, image_embedding=embedding), full(recoloured, valid, image_embedding=embedding)
        )


def test_no_image_encoder_has_no_dinov3_and_no_film():
    net = build("no_image_encoder").eval()
    assert net.image_encoder is None and net.film is None and net.image_encoder_pretrained is None
    assert not any("vit" in name for name, _ in net.named_parameters())
    points, valid = random_cloud()
    with torch.no_grad():
        assert net(points, valid).shape == (2, 64, 64)
    with pytest.raises(RuntimeError, match="no image encoder"):
        net.encode_image(image())


def test_zero_init_film_ignores_the_embedding_until_perturbed():
    net = build("full").eval()
    points, valid = random_cloud()
    first, second = torch.randn(2, 32), torch.randn(2, 32)
    with torch.no_grad():
        assert torch.equal(net(points, valid, image_embedding=first), net(points, valid, image_embedding=second))
        perturb_film(net)
        changed = (net(points, valid, image_embedding=first) - net(points, valid, image_embedding=second)).abs()
    assert changed.max() > 1e-4


def test_cached_embedding_equals_encoding_the_image():
    net = build("full").eval()
    perturb_film(net)
    points, valid = random_cloud()
    frames = image()
    with torch.no_grad():
        from_image = net(points, valid, image=frames)
        from_cache = net(points, valid, image_embedding=net.encode_image(frames))
    assert torch.equal(from_image, from_cache)


def test_image_inputs_are_checked():
    net = build("full").eval()
    points, valid = random_cloud()
    with pytest.raises(ValueError, match="exactly one"):
        net(points, valid)
    with pytest.raises(ValueError, match="exactly one"):
        net(points, valid, image=image(), image_embedding=torch.zeros(2, 32))
    with pytest.raises(ValueError, match="expected"):
        net(points, valid, image_embedding=torch.zeros(2, 31))
    with pytest.raises(ValueError, match="points"):
        net(points[..., :3], valid, image=image())
    with pytest.raises(ValueError, match="point_valid"):
        net(points, valid.float(), image=image())


@pytest.mark.parametrize("training", [False, True])
def test_empty_point_cloud_gives_a_finite_costmap(training):
    net = build("full").train(training)
    points = torch.rand(2, 50, 6)
    valid = torch.zeros(2, 50, dtype=torch.bool)
    costmap = net(points, valid, image=image())
    assert costmap.shape == (2, 64, 64) and torch.isfinite(costmap).all()
    assert costmap.min() >= 0.0 and costmap.max() <= 1.0
    if training:
        costmap.mean().backward()
        assert all(torch.isfinite(p.grad).all() for p in net.parameters() if p.grad is not None)


def test_a_training_step_reaches_every_trainable_stage():
    config = compose_config("full", *SMALL_GRID, *TINY_ENCODER)
    net = instantiate(config.model).train()
    loss = instantiate(config.loss)
    assert isinstance(loss, CostmapLoss) and loss.delta == 0.1 and loss.lambda_s == 0.1
    points, valid = random_cloud()
    label = torch.rand(2, 64, 64)
    mask = torch.rand(2, 64, 64) > 0.7
    terms = loss(net(points, valid, image=image()), label, mask)
    terms.total.backward()
    assert math.isfinite(terms.total.item())
    for stage in (net.vfe.linear, net.backbone.stem[0], net.head.predict, net.film.mlp[-1]):
        assert stage.weight.grad.abs().sum() > 0
    assert all(p.grad is None for p in net.image_encoder.parameters())  # frozen


def test_missing_weights_path_is_a_clear_error(tmp_path):
    missing = tmp_path / "dinov3_vits16.pth"
    grid = dict(x_min_m=0.0, x_max_m=6.4, y_min_m=-3.2, y_max_m=3.2, z_min_m=-1.0, z_max_m=1.0, cell_size_m=0.1)
    with pytest.raises(FileNotFoundError, match="dinov3_vits16.pth"):
        CostmapNet(grid, image_encoder={"weights_path": str(missing)})
    # Through Hydra the same error is the cause of its InstantiationException.
    with pytest.raises(InstantiationException) as error:
        build("full", f"image_encoder.weights_path={missing}")
    assert isinstance(error.value.__cause__, FileNotFoundError)


def test_paper_config_resnet50_and_vit_s16():
    """The paper's network: ResNet-50 + FPN, DINOv3 ViT-S/16 (random init here), default grid."""
    config = compose_config("full", "model.backbone_depth=50", "model.fpn_channels=256")
    net = instantiate(config.model).eval()
    encoder_parameters = sum(p.numel() for p in net.image_encoder.parameters())
    assert 21e6 <= encoder_parameters <= 22e6  # ViT-S/16: 21,596,544
    assert net.image_encoder.embedding_dim == 384 and net.image_encoder.pretrained is False
    vit = net.image_encoder.vit.config
    assert (vit.num_hidden_layers, vit.num_attention_heads, vit.intermediate_size, vit.patch_size) == (12, 6, 1536, 16)
    assert vit.num_register_tokens == 4
    assert [len(stage) for stage in net.backbone.stages] == [3, 4, 6, 3]
    assert net.backbone.level_channels == (256, 512, 1024, 2048)
    assert net.grid.shape == (100, 100)  # 20 m x 20 m at 0.2 m (conf/bev/default.yaml)
    points, valid = random_cloud(batch=1, points=2000, x_max_m=18.0, y_half_m=10.0)
    camera = torch.rand(1, 3, 180, 320)  # resized to 224 x 224 inside
    with torch.no_grad():
        embedding = net.encode_image(camera)
        costmap = net(points, valid, image_embedding=embedding)
    assert embedding.shape == (1, 384)
    assert costmap.shape == (1, 100, 100) and 0.0 <= costmap.min() <= costmap.max() <= 1.0


def test_network_started_at_a_constant_predicts_it_everywhere_and_still_learns():
    net = build("full").train()
    net.head.start_at(0.25)
    points, valid = random_cloud()
    costmap = net(points, valid, image=image())
    torch.testing.assert_close(costmap, torch.full((2, 64, 64), 0.25))
    label = torch.zeros(2, 64, 64)
    label[:, :32] = 1.0  # structure the constant cannot fit
    CostmapLoss()(costmap, label, torch.ones(2, 64, 64, dtype=torch.bool)).total.backward()
    assert net.head.predict.weight.grad.abs().sum() > 0  # the zeroed layer gets gradient at once


def test_pillar_max_matches_scatter_amax_in_value_and_gradient_ties_included():
    from marstrav.models.pillars import pillar_max

    generator = torch.Generator().manual_seed(0)
    pillar_of_point = torch.tensor([0, 0, 1, 1, 1, 2])
    values = torch.randn(6, 3, generator=generator)
    values[2] = values[3] = values[2:5].amax(dim=0) + 1  # points 2 and 3 tie at pillar 1's max, every channel
    values[0, 0] = values[1, 0] = -1.0  # and one in pillar 0, channel 0
    upstream = torch.randn(3, 3, generator=generator)
    a, b = values.clone().requires_grad_(), values.clone().requires_grad_()
    ours = pillar_max(a, pillar_of_point, 3)
    index = pillar_of_point.unsqueeze(1).expand(6, 3)
    torchs = b.new_zeros(3, 3).scatter_reduce(0, index, b, reduce="amax", include_self=False)
    assert torch.equal(ours, torchs)
    (ours * upstream).sum().backward()
    (torchs * upstream).sum().backward()
    assert torch.equal(a.grad, b.grad)
    # worked: a tie halves the gradient between its points
    assert a.grad[2, 1] == a.grad[3, 1] == upstream[1, 1] / 2 and a.grad[0, 0] == upstream[0, 0] / 2
    assert a.grad[5].tolist() == upstream[2].tolist()  # a one-point pillar passes it whole
