"""DDPG learner: TD targets, discounts, soft updates, determinism, acting, checkpoints.

Tests that take ``backend`` run on the torch reference and on the numba backend alike (their
agreement with each other is tests/agents/test_agents_compiled.py).
"""

import math

import numpy as np
import pytest
import torch

from crestrl.agents.backends.torch_backend import soft_update, td_target
from crestrl.agents.ddpg import DDPG, discount_for
from crestrl.agents.replay import ReplaySample
from crestrl.config import DDPGConfig

SMALL = {"hidden": (16, 16), "memory_size": 256, "learning_starts": 32, "batch_size": 16}


@pytest.fixture(params=["torch", "numba"])
def backend(request):
    return request.param


def _sample(seed, n=16, obs_dim=4, act_dim=1):
    g = torch.Generator().manual_seed(seed)
    return ReplaySample(
        obs=torch.randn(n, obs_dim, generator=g),
        act=torch.rand(n, act_dim, generator=g) * 2 - 1,
        reward=torch.randn(n, generator=g),
        next_obs=torch.randn(n, obs_dim, generator=g),
        discount=torch.full((n,), 0.9),
    )


def _weights(agent):
    nets = (agent.actor, agent.critic, agent.actor_target, agent.critic_target)
    return torch.cat([p.detach().flatten() for n in nets for p in n.parameters()])


# ----------------------------------------------------------------------------- TD target


def test_td_target_termination_is_the_reward():
    r, q = torch.tensor([-0.1, 0.0]), torch.tensor([-5.0, -3.0])
    assert td_target(r, torch.zeros(2), q).tolist() == pytest.approx([-0.1, 0.0])


def test_td_target_truncation_bootstraps_with_gamma():
    # A truncated (not terminated) step keeps its discount gamma: y = r + gamma Q'.
    y = td_target(torch.tensor([-0.1]), torch.tensor([0.99]), torch.tensor([-2.0]))
    assert y.item() == pytest.approx(-0.1 + 0.99 * -2.0)


def test_td_target_gamma_0_and_gamma_1():
    r, q = torch.tensor([0.5]), torch.tensor([10.0])
    g0 = discount_for(0.0, 1, False)
    g1 = discount_for(1.0, 1, False)
    assert td_target(r, torch.from_numpy(g0), q).item() == pytest.approx(0.5)  # followers
    assert td_target(r, torch.from_numpy(g1), q).item() == pytest.approx(10.5)  # leaders


def test_discount_for():
    d = discount_for(0.9, [1, 3, 3, 10], [False, False, True, False])
    assert d.dtype == np.float32
    np.testing.assert_allclose(d, [0.9, 0.729, 0.0, 0.9**10], rtol=1e-6)
    assert float(discount_for(1.0, 5, False)) == 1.0
    assert float(discount_for(0.0, 1, False)) == 0.0
    with pytest.raises(ValueError):
        discount_for(0.9, 0, False)


# ----------------------------------------------------------------------------- soft update


def test_soft_update_rate_0_1_on_known_tensors():
    target, source = torch.nn.Linear(2, 1), torch.nn.Linear(2, 1)
    target.register_buffer("running", torch.tensor([0.0]))
    source.register_buffer("running", torch.tensor([10.0]))
    with torch.no_grad():
        target.weight.copy_(torch.tensor([[1.0, 2.0]]))
        target.bias.fill_(0.0)
        source.weight.copy_(torch.tensor([[3.0, -2.0]]))
        source.bias.fill_(1.0)
    soft_update(target, source, 0.1)  # paper eq. 14 with phi = 0.1
    assert target.weight.flatten().tolist() == pytest.approx([1.2, 1.6])
    assert target.bias.item() == pytest.approx(0.1)
    assert target.running.item() == pytest.approx(1.0)
    assert source.weight.flatten().tolist() == [3.0, -2.0]  # source untouched


def test_soft_update_rate_1_copies():
    target, source = torch.nn.Linear(3, 2), torch.nn.Linear(3, 2)
    soft_update(target, source, 1.0)
    assert torch.equal(target.weight, source.weight) and torch.equal(target.bias, source.bias)


# ----------------------------------------------------------------------------- determinism


@pytest.mark.parametrize("action", ["angle", "direction"])
def test_same_seed_same_weights_after_20_updates(action, backend):
    cfg = DDPGConfig(action=action, backend=backend, **SMALL)
    a, b, c = DDPG(4, cfg, seed=3), DDPG(4, cfg, seed=3), DDPG(4, cfg, seed=4)
    act_dim = a.critic_dim
    assert torch.equal(_weights(a), _weights(b))
    assert not torch.equal(_weights(a), _weights(c))
    for i in range(20):
        s = _sample(i, act_dim=act_dim)
        la, lb = a.update(s), b.update(s)
        c.update(s)
        assert la == lb
    assert torch.equal(_weights(a), _weights(b))
    diff = (_weights(a) - _weights(c)).abs().max().item()
    assert diff > 1e-3
    assert a.updates == 20


def test_targets_start_equal_and_move_by_the_soft_rate(backend):
    agent = DDPG(4, DDPGConfig(target_rate=0.1, backend=backend, **SMALL), seed=0)
    for t, s in zip(agent.actor_target.parameters(), agent.actor.parameters(), strict=True):
        assert torch.equal(t, s) and not t.requires_grad
    before_t = [p.clone() for p in agent.critic_target.parameters()]
    agent.update(_sample(0))
    for t0, t1, s in zip(
        before_t, agent.critic_target.parameters(), agent.critic.parameters(), strict=True
    ):
        torch.testing.assert_close(t1, t0 + 0.1 * (s - t0))


def test_update_logs_and_critic_uses_replayed_actions(backend):
    agent = DDPG(4, DDPGConfig(backend=backend, **SMALL), seed=0)
    s = _sample(0)
    logs = agent.update(s)
    assert set(logs) == {"losses/critic", "losses/actor", "values/q_mean", "values/target_mean"}
    assert all(math.isfinite(v) for v in logs.values())
    # Critic loss is computed on the stored actions: changing them changes the loss.
    other = DDPG(4, DDPGConfig(backend=backend, **SMALL), seed=0)
    logs2 = other.update(s._replace(act=-s.act))
    assert logs2["losses/critic"] != logs["losses/critic"]
    assert logs2["values/target_mean"] == logs["values/target_mean"]


def test_critic_regresses_to_the_td_target(backend):
    # Fixed sample, discount 0: Q(s, a) must approach r (100 steps of Adam at lr 1e-2).
    cfg = DDPGConfig(critic_lr=1e-2, actor_lr=1e-6, backend=backend, **SMALL)
    agent = DDPG(4, cfg, seed=0)
    s = _sample(0)._replace(discount=torch.zeros(16))
    first = agent.update(s)["losses/critic"]
    for _ in range(100):
        last = agent.update(s)["losses/critic"]
    assert last < 0.02 * first


# ----------------------------------------------------------------------------- acting


def test_act_shapes_noise_and_clipping(backend):
    agent = DDPG(4, DDPGConfig(backend=backend, **SMALL), seed=0)
    obs = np.random.default_rng(0).standard_normal((6, 4)).astype(np.float32)
    raw0, d0 = agent.act(obs, explore=False)
    assert raw0.shape == (6, 1) and d0.shape == (6, 2)
    np.testing.assert_allclose(np.linalg.norm(d0, axis=1), 1.0, rtol=1e-6)
    np.testing.assert_allclose(d0, agent.policy_directions(obs), atol=1e-6)
    raw1, _ = agent.act(obs, explore=True)
    assert np.all(np.abs(raw1) <= 1.0) and not np.allclose(raw1, raw0)
    assert agent.env_steps == 1
    assert agent.critic_input(raw1).shape == (6, 1)


def test_direction_exploration_rotates_and_keeps_the_length(backend):
    cfg = DDPGConfig(
        action="direction", noise="gaussian_angle", angle_sigma=0.3, backend=backend, **SMALL
    )
    agent = DDPG(4, cfg, seed=0)
    obs = np.random.default_rng(0).standard_normal((5000, 4)).astype(np.float32)
    raw0, d0 = agent.act(obs, explore=False)
    raw1, d1 = agent.act(obs, explore=True)
    np.testing.assert_allclose(np.linalg.norm(raw1, axis=1), np.linalg.norm(raw0, axis=1), 1e-5)
    turn = np.arctan2(d0[:, 0] * d1[:, 1] - d0[:, 1] * d1[:, 0], (d0 * d1).sum(1))
    assert turn.std() == pytest.approx(0.3, rel=0.05)
    np.testing.assert_allclose(agent.critic_input(raw1), d1, atol=1e-6)


def test_noise_decay_and_reset_of_slots():
    cfg = DDPGConfig(sigma_final=0.02, sigma_decay_steps=10, **SMALL)
    agent = DDPG(4, cfg, seed=0)
    obs = np.zeros((3, 4), dtype=np.float32)
    assert agent.noise_scale() == 1.0
    for _ in range(5):
        agent.act(obs, explore=True)
    assert agent.noise_scale() == pytest.approx((0.2 + 0.5 * (0.02 - 0.2)) / 0.2)
    agent.reset_noise([1])
    assert agent._noise is not None and agent._noise.x[1, 0] == 0 and agent._noise.x[0, 0] != 0
    with pytest.raises(ValueError):
        agent.act(np.zeros((4, 4), dtype=np.float32), explore=True)
    agent.reset_noise(n_slots=4)
    agent.act(np.zeros((4, 4), dtype=np.float32), explore=True)


def test_acting_leaves_global_rngs_alone(backend):
    # Reading the legacy global state is the point here (nothing may advance it).
    np_before = np.random.get_state()[1].copy()  # noqa: NPY002
    torch_before = torch.get_rng_state()
    agent = DDPG(4, DDPGConfig(backend=backend, **SMALL), seed=0)
    agent.act(np.zeros((2, 4), dtype=np.float32), explore=True)
    agent.update(_sample(0))
    assert np.array_equal(np.random.get_state()[1], np_before)  # noqa: NPY002
    assert torch.equal(torch.get_rng_state(), torch_before)


def test_train_step_waits_for_learning_starts_and_scales_rewards(backend):
    cfg = DDPGConfig(reward_scale=10.0, updates_per_step=2, backend=backend, **SMALL)
    agent = DDPG(4, cfg, seed=0)
    obs = np.zeros((16, 4), dtype=np.float32)
    raw, _ = agent.act(obs, explore=True)
    agent.store(obs, raw, np.full(16, -0.1), obs, agent.discount(np.ones(16), np.zeros(16)))
    assert agent.train_step() == {} and agent.updates == 0  # 16 < learning_starts = 32
    assert agent.replay.reward[0] == pytest.approx(-1.0)
    assert agent.replay.discount[0] == pytest.approx(1.0)  # gamma = 1 (paper, leaders)
    agent.store(obs, raw, np.zeros(16), obs, np.zeros(16))
    assert agent.train_step() and agent.updates == 2


# ----------------------------------------------------------------------------- checkpoints


def _trained(action, seed=5, backend="torch"):
    cfg = DDPGConfig(action=action, backend=backend, **SMALL)
    agent = DDPG(4, cfg, seed=seed)
    rng = np.random.default_rng(0)
    for _ in range(6):
        obs = rng.standard_normal((8, 4)).astype(np.float32)
        raw, _ = agent.act(obs, explore=True)
        agent.store(obs, raw, rng.standard_normal(8), obs, np.full(8, 0.9))
        agent.train_step()
    return agent


@pytest.mark.parametrize("action", ["angle", "direction"])
def test_save_load_round_trip(tmp_path, action, backend):
    agent = _trained(action, backend=backend)
    assert agent.updates > 0
    path = tmp_path / "ckpt" / "agent.pt"
    agent.save(path)
    assert [p.name for p in path.parent.iterdir()] == ["agent.pt"]  # no temp file left
    restored = DDPG(4, DDPGConfig(action=action, backend=backend, **SMALL), seed=999)
    restored.load(path)
    built = DDPG.from_checkpoint(path)
    obs = np.random.default_rng(1).standard_normal((8, 4)).astype(np.float32)
    for other in (restored, built):
        assert torch.equal(_weights(other), _weights(agent))
        np.testing.assert_array_equal(other.policy_directions(obs), agent.policy_directions(obs))
    # Exploration, minibatches and Adam moments continue identically.
    for _ in range(3):
        ra, da = agent.act(obs, explore=True)
        rb, db = restored.act(obs, explore=True)
        np.testing.assert_array_equal(ra, rb)
        np.testing.assert_array_equal(da, db)
        assert agent.train_step() == restored.train_step()
    assert torch.equal(_weights(restored), _weights(agent))
    assert restored.updates == agent.updates and restored.env_steps == agent.env_steps


def test_state_dict_is_a_copy_and_shapes_are_checked(backend):
    agent = _trained("angle", backend=backend)
    state = agent.state_dict()
    twin = DDPG(4, DDPGConfig(backend=backend, **SMALL), seed=1)
    twin.load_state_dict(state)
    agent.train_step()  # must not change the twin through shared optimiser tensors
    assert not torch.equal(_weights(agent), _weights(twin))
    twin.load_state_dict(state)
    twin.train_step()
    assert torch.equal(_weights(agent), _weights(twin))
    with pytest.raises(ValueError):
        DDPG(4, DDPGConfig(action="direction", **SMALL), seed=0).load_state_dict(state)
    with pytest.raises(ValueError):
        DDPG(5, DDPGConfig(**SMALL), seed=0).load_state_dict(state)


def test_loaded_learning_rates_follow_the_new_config(tmp_path, backend):
    agent = _trained("angle", backend=backend)
    agent.save(tmp_path / "a.pt", include_replay=False)
    fine = DDPG(4, DDPGConfig(actor_lr=2e-5, critic_lr=3e-5, backend=backend, **SMALL), seed=0)
    fine.load(tmp_path / "a.pt")
    assert fine.actor_opt.param_groups[0]["lr"] == 2e-5
    assert fine.critic_opt.param_groups[0]["lr"] == 3e-5
    assert len(fine.replay) == 0
