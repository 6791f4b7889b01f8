"""FiLM: gamma = 1 + MLP, zero-initialised; modulates p3 and p4 only."""

import pytest
import torch

from marstrav.models.film import FiLM

torch.set_num_threads(2)


def pyramid(channels=2, batch=1):
    torch.manual_seed(0)
    return tuple(torch.randn(batch, channels, size, size) for size in (8, 4, 2, 1))


def test_zero_init_is_the_identity():
    film = FiLM(embedding_dim=5, level_channels=(2, 2, 2, 2))
    features = pyramid()
    out = film(features, torch.randn(1, 5))
    for before, after in zip(features, out):
        assert torch.equal(before, after)


def test_gamma_and_beta_by_hand():
    film = FiLM(embedding_dim=3, level_channels=(2, 2, 2, 2), modulated_levels=(3, 4))
    with torch.no_grad():
        # Output layout: p3 (delta_gamma[2], beta[2]), then p4 (delta_gamma[2], beta[2]).
        film.mlp[-1].bias.copy_(torch.tensor([0.5, -1.0, 0.25, 3.0, 1.0, 0.0, -2.0, 0.5]))
    p3 = torch.tensor([1.0, 2.0]).view(1, 2, 1, 1).expand(1, 2, 2, 2)
    p4 = torch.tensor([4.0, -1.0]).view(1, 2, 1, 1)
    features = (torch.zeros(1, 2, 8, 8), torch.zeros(1, 2, 4, 4), p3, p4)
    _, _, q3, q4 = film(features, torch.zeros(1, 3))
    # p3: (1 + 0.5) * 1 + 0.25 = 1.75 ; (1 - 1) * 2 + 3 = 3.
    assert torch.equal(q3, torch.tensor([1.75, 3.0]).view(1, 2, 1, 1).expand(1, 2, 2, 2))
    # p4: (1 + 1) * 4 - 2 = 6 ; (1 + 0) * -1 + 0.5 = -0.5.
    assert torch.equal(q4, torch.tensor([6.0, -0.5]).view(1, 2, 1, 1))


def test_only_p3_and_p4_change():
    film = FiLM(embedding_dim=4, level_channels=(2, 2, 2, 2))
    torch.manual_seed(3)
    torch.nn.init.normal_(film.mlp[-1].weight)
    torch.nn.init.normal_(film.mlp[-1].bias)
    features = pyramid(batch=2)
    out = film(features, torch.randn(2, 4))
    assert torch.equal(out[0], features[0]) and torch.equal(out[1], features[1])
    assert not torch.allclose(out[2], features[2]) and not torch.allclose(out[3], features[3])


def test_embedding_is_per_frame():
    film = FiLM(embedding_dim=2, level_channels=(1, 1, 1, 1))
    with torch.no_grad():
        film.mlp[0].bias.zero_()
        film.mlp[-1].weight.fill_(1.0)
    features = tuple(torch.ones(2, 1, 2, 2) for _ in range(4))
    out = film(features, torch.tensor([[0.0, 0.0], [1.0, 1.0]]))
    assert torch.equal(out[3][0], features[3][0])  # zero embedding -> hidden 0 -> identity
    assert not torch.equal(out[3][1], features[3][1])


def test_levels_outside_the_pyramid_are_refused():
    with pytest.raises(ValueError, match="modulated_levels"):
        FiLM(embedding_dim=4, level_channels=(2, 2, 2, 2), modulated_levels=(5,))
