"""Networks: He initialisation, output shapes and the action parameterisations."""

import math

import numpy as np
import pytest
import torch

from crestrl.agents.networks import Actor, Critic, mlp


def test_he_init_std_is_sqrt_2_over_fan_in():
    g = torch.Generator().manual_seed(0)
    net = mlp([200, 400, 300, 1], generator=g)
    linears = [m for m in net if isinstance(m, torch.nn.Linear)]
    for layer in linears[:-1]:
        expected = math.sqrt(2.0 / layer.in_features)
        assert layer.weight.std().item() == pytest.approx(expected, rel=0.02)
        assert layer.weight.mean().item() == pytest.approx(0.0, abs=0.01 * expected)
        assert torch.count_nonzero(layer.bias).item() == 0
    # Last layer: torch's nn.Linear default, uniform in +-1/sqrt(fan_in), std = bound/sqrt(3).
    bound = 1.0 / math.sqrt(300)
    assert linears[-1].weight.abs().max().item() <= bound


def test_building_a_network_leaves_global_torch_rng_alone():
    torch.manual_seed(123)
    before = torch.get_rng_state()
    Actor(4, "direction", generator=torch.Generator().manual_seed(1))
    assert torch.equal(torch.get_rng_state(), before)


def test_actor_shapes_and_ranges():
    obs = torch.randn(7, 4, generator=torch.Generator().manual_seed(0))
    angle = Actor(4, "angle", generator=torch.Generator().manual_seed(0))
    raw = angle(obs)
    assert raw.shape == (7, 1) and raw.abs().max().item() <= 1.0
    assert angle.to_critic_input(raw) is raw
    direction = Actor(4, "direction", generator=torch.Generator().manual_seed(0))
    raw2 = direction(obs)
    assert raw2.shape == (7, 2)
    unit = direction.to_direction(raw2)
    assert torch.allclose(torch.linalg.vector_norm(unit, dim=-1), torch.ones(7))
    assert torch.equal(direction.to_critic_input(raw2), unit)


def test_angle_mapping_psi_is_pi_a_plus_1():
    actor = Actor(4, "angle")
    a = torch.tensor([[-1.0], [-0.5], [0.0], [0.5]])
    d = actor.to_direction(a).numpy()
    expected = np.array([[1, 0], [0, 1], [-1, 0], [0, -1]], dtype=np.float32)
    np.testing.assert_allclose(d, expected, atol=1e-6)


def test_direction_zero_guard_gives_no_force_and_finite_gradient():
    actor = Actor(4, "direction")
    u = torch.tensor([[0.0, 0.0], [3.0, 4.0], [1e-13, 0.0]], requires_grad=True)
    d = actor.to_direction(u)
    np.testing.assert_allclose(d.detach().numpy(), [[0.0, 0.0], [0.6, 0.8], [0.0, 0.0]], atol=1e-6)
    d.sum().backward()
    assert torch.isfinite(u.grad).all()
    assert torch.equal(u.grad[0], torch.zeros(2))  # no direction, nothing to learn from


def test_critic_takes_state_and_action():
    critic = Critic(4, 2, (8, 8), generator=torch.Generator().manual_seed(0))
    obs, act = torch.zeros(5, 4), torch.zeros(5, 2)
    q = critic(obs, act)
    assert q.shape == (5,)
    # The action changes Q: the critic really reads the replayed action (docs/model/agents.md 2.9).
    assert not torch.equal(critic(obs, act + 1.0), q)
