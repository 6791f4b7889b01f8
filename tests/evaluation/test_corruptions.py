"""Test-time corruptions: the configured amounts, what they touch, and no in-place edits."""

import numpy as np
import pytest
import torch

from marstrav.config_types import to_typed
from marstrav.evaluation.corruptions import (
    CORRUPTIONS,
    Corruption,
    add_noise,
    apply_corruption,
    occlude_image,
    occlusion_mask,
    sparsify_points,
)
from marstrav.models.image_encoder import DinoV3ImageEncoder
from marstrav.testing.config import typed_config

torch.set_num_threads(2)


def clean_batch(batch=2, n_points=1000, height=60, width=80, seed=0):
    """Images in [0.2, 0.8] (no pixel is 0, none clips under 0.05 noise); frame 1 padded."""
    generator = torch.Generator().manual_seed(seed)
    image = 0.2 + 0.6 * torch.rand(batch, 3, height, width, generator=generator)
    points = torch.rand(batch, n_points, 6, generator=generator) * 4.0
    valid = torch.ones(batch, n_points, dtype=torch.bool)
    valid[1, int(0.6 * n_points) :] = False
    points[~valid] = 0.0
    return points, valid, image


def test_config_file_matches_the_defaults():
    config = typed_config("eval.corruptions")  # ARCHITECTURE.md's levels
    assert (config.occlusion_fraction, config.sparse_keep_fraction) == (0.25, 0.7)
    assert (config.image_noise_sigma, config.point_noise_sigma_m) == (0.05, 0.02)
    assert config.occlusion_rect_area_range == (0.02, 0.08) and config.occlusion_fill == "zero"
    with pytest.raises(ValueError, match=r"^eval\.corruptions\.occlusion_fractoin: Key 'occlusion_fractoin' not in"):
        to_typed({"occlusion_fractoin": 0.2}, Corruption, "eval.corruptions")


@pytest.mark.parametrize("fraction", [0.25, 0.1, 0.6])
@pytest.mark.parametrize("shape", [(60, 80), (37, 53)])
def test_occlusion_masks_the_configured_fraction_exactly(fraction, shape):
    config = typed_config("eval.corruptions", occlusion_fraction=fraction)
    rng = np.random.default_rng(1)
    for _ in range(5):
        mask = occlusion_mask(*shape, config, rng)
        # Exact to the pixel: round(fraction * H * W), so within 1 / (H W) of the fraction.
        assert mask.sum() == round(fraction * shape[0] * shape[1])
        assert abs(mask.mean() - fraction) <= 1.0 / mask.size


def test_occlusion_is_several_random_rectangles_not_a_fixed_band():
    config = typed_config("eval.corruptions")
    masks = [occlusion_mask(60, 80, config, np.random.default_rng(seed)) for seed in range(4)]
    assert not np.array_equal(masks[0], masks[1])
    assert np.array_equal(masks[0], occlusion_mask(60, 80, config, np.random.default_rng(0)))
    # Rectangles of at most 8 % each: 25 % needs several, so no single rectangle holds it all.
    rows, cols = np.nonzero(masks[0])
    bounding_box = (rows.max() - rows.min() + 1) * (cols.max() - cols.min() + 1)
    assert bounding_box > masks[0].sum() * 1.2


@pytest.mark.parametrize("fill", ["zero", "mean"])
def test_occluded_pixels_take_the_fill_and_the_rest_is_untouched(fill):
    _, _, image = clean_batch()
    before = image.clone()
    occluded = occlude_image(image, typed_config("eval.corruptions", occlusion_fill=fill), np.random.default_rng(2))
    assert torch.equal(image, before)
    changed = (occluded != image).any(dim=1)  # (B, H, W)
    assert changed.float().mean(dim=(1, 2)).tolist() == pytest.approx([0.25, 0.25], abs=1 / (60 * 80))
    expected = torch.zeros(2, 3) if fill == "zero" else image.mean(dim=(2, 3))
    for b in range(2):
        assert torch.allclose(occluded[b][:, changed[b]], expected[b][:, None].expand(3, int(changed[b].sum())))
    assert torch.equal(occluded.permute(0, 2, 3, 1)[~changed], image.permute(0, 2, 3, 1)[~changed])


def test_sparse_keeps_70_percent_of_each_frames_valid_points():
    points, valid, _ = clean_batch(n_points=2000)
    before_points, before_valid = points.clone(), valid.clone()
    sparse_points, sparse_valid = sparsify_points(points, valid, 0.7, np.random.default_rng(3))
    assert torch.equal(points, before_points) and torch.equal(valid, before_valid)
    for b in range(2):
        kept = int(sparse_valid[b].sum())
        assert abs(kept / int(valid[b].sum()) - 0.7) <= 0.01
    assert not (sparse_valid & ~valid).any()  # only valid points are kept
    assert torch.equal(sparse_points[sparse_valid], points[sparse_valid])
    assert (sparse_points[~sparse_valid] == 0).all()  # dropped points become padding
    # A random draw, not a cut of the tail: kept points span the whole cloud.
    kept_index = torch.nonzero(sparse_valid[0]).squeeze(1)
    assert kept_index.max() > 1900 and kept_index.min() < 100


def test_noise_has_the_configured_sigmas_and_touches_only_xyz():
    points, valid, image = clean_batch(batch=2, n_points=20000, height=100, width=100)
    before_points, before_image = points.clone(), image.clone()
    noisy_image, noisy_points = add_noise(image, points, valid, 0.05, 0.02, np.random.default_rng(4))
    assert torch.equal(points, before_points) and torch.equal(image, before_image)
    image_std = float((noisy_image - image).std())
    point_std = float((noisy_points - points)[..., :3][valid].std())
    assert abs(image_std / 0.05 - 1) < 0.05
    assert abs(point_std / 0.02 - 1) < 0.05
    assert torch.equal(noisy_points[..., 3:], points[..., 3:])  # r, g, b untouched
    assert torch.equal(noisy_points[~valid], points[~valid])  # padding untouched


def test_noisy_pixels_are_clipped_to_the_unit_interval():
    bright = torch.full((1, 3, 50, 50), 0.99)
    noisy, _ = add_noise(
        bright, torch.zeros(1, 1, 6), torch.ones(1, 1, dtype=torch.bool), 0.05, 0.0, np.random.default_rng(5)
    )
    assert noisy.max() <= 1.0 and noisy.min() >= 0.0 and (noisy < 0.99).any()


@pytest.mark.parametrize("name", CORRUPTIONS)
def test_each_row_changes_its_inputs_and_leaves_the_clean_tensors_alone(name):
    points, valid, image = clean_batch()
    clean = (points.clone(), valid.clone(), image.clone())
    corrupted = apply_corruption(name, points, valid, image, np.random.default_rng(6), typed_config("eval.corruptions"))
    assert all(torch.equal(a, b) for a, b in zip((points, valid, image), clean))
    points_changed = not (torch.equal(corrupted.points, points) and torch.equal(corrupted.point_valid, valid))
    image_changed = not torch.equal(corrupted.image, image)
    expected = {"occluded_image": (False, True), "sparse_pointcloud": (True, False), "noisy_inputs": (True, True)}
    assert (points_changed, image_changed) == expected[name]
    assert corrupted.image_changed == image_changed


def test_the_image_embedding_the_model_sees_differs_from_the_clean_one():
    encoder = DinoV3ImageEncoder(
        hidden_size=32, num_hidden_layers=2, num_attention_heads=2, intermediate_size=64, image_size_px=32
    ).eval()
    points, valid, image = clean_batch()
    with torch.no_grad():
        clean = encoder(image)
        for name in CORRUPTIONS:
            inputs = apply_corruption(
                name, points, valid, image, np.random.default_rng(7), typed_config("eval.corruptions")
            )
            embedding = encoder(inputs.image)
            assert torch.equal(embedding, clean) != inputs.image_changed, name


def test_draws_go_frame_by_frame_so_batching_and_padding_do_not_matter():
    points, valid, image = clean_batch()
    together = apply_corruption(
        "noisy_inputs", points, valid, image, np.random.default_rng(8), typed_config("eval.corruptions")
    )
    rng = np.random.default_rng(8)
    n_valid_1 = int(valid[1].sum())
    first = apply_corruption("noisy_inputs", points[:1], valid[:1], image[:1], rng, typed_config("eval.corruptions"))
    second = apply_corruption(
        "noisy_inputs", points[1:, :n_valid_1], valid[1:, :n_valid_1], image[1:], rng, typed_config("eval.corruptions")
    )
    assert torch.equal(together.image, torch.cat([first.image, second.image]))
    assert torch.equal(together.points[0], first.points[0])
    assert torch.equal(together.points[1, :n_valid_1], second.points[0])


def test_unknown_corruption_and_missing_image_are_refused():
    points, valid, image = clean_batch()
    with pytest.raises(ValueError, match="unknown corruption"):
        apply_corruption("blur", points, valid, image, np.random.default_rng(0), typed_config("eval.corruptions"))
    with pytest.raises(ValueError, match="needs the image"):
        apply_corruption(
            "occluded_image", points, valid, None, np.random.default_rng(0), typed_config("eval.corruptions")
        )
