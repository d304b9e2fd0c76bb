"""The critic's time input (``*_agent.time_input``): time limits as Pardo et al. (2018) treat
them, so that gamma = 1 has finite values.

The collector stores the time left of the training episode as the last column of the critic's
states and ends a decision's value at the cap; the actor never sees the column. On a chain
that never terminates, gamma = 1 with the time input learns the finite value of the time
left, and without it (the cap bootstraps) the value falls without bound.
"""

import numpy as np
import pytest
import torch

from crestrl.agents.ddpg import DDPG, with_time_left
from crestrl.config import DDPGConfig, load_config
from crestrl.errors import CrestrlError
from crestrl.training.collector import Collector
from crestrl.training.learners import widen_inputs

CAP, K = 60, 5


def _collect(time_input: bool, steps: int = 400):
    cfg = load_config(
        "single_leader",
        [
            "train.n_worlds=4",
            f"train.action_repeat={K}",
            f"train.episode_max_steps={CAP}",
            f"leader_agent.time_input={str(time_input).lower()}",
            "leader_agent.gamma=1.0",
            "leader_agent.hidden=[16]",
            "leader_agent.memory_size=50000",
        ],
    )
    got = []

    def store(name, obs, raw, reward, next_obs, discount):
        got.append((obs.copy(), next_obs.copy(), np.asarray(discount).copy()))

    col = Collector(cfg, store=store)
    for t in range(steps):
        col.step(t)
    obs, nxt, disc = (np.concatenate(x) for x in zip(*got, strict=True))
    return col, obs, nxt, disc


def test_the_critic_states_end_in_the_time_left_and_the_cap_ends_the_value():
    col, obs, nxt, disc = _collect(True)
    agent = col.agents["leader"]
    assert obs.shape[1] == nxt.shape[1] == agent.obs_dim + 1 == agent.critic_obs_dim
    before, after = obs[:, -1].astype(np.float64), nxt[:, -1].astype(np.float64)
    # the time left is a fraction of the cap, on the decision grid, and falls by the steps held
    assert np.all((before > 0) & (before <= 1)) and np.all((after >= 0) & (after < before))
    np.testing.assert_allclose(before * CAP, np.round(before * CAP), atol=1e-4)
    held = np.round((before - after) * CAP)
    assert np.all((held >= 1) & (held <= K))
    cut = np.isclose(after, 0.0)
    assert cut.any() and (~cut).any()
    assert np.all(disc[cut] == 0.0)  # the cap: no bootstrap
    # every other decision bootstraps with gamma^k = 1, except at arrival
    assert set(np.unique(disc[~cut])) <= {0.0, 1.0} and (disc[~cut] == 1.0).any()
    # the actor acts on the state without the column
    assert agent.actor.obs_dim == agent.obs_dim


def test_without_the_time_input_the_cap_bootstraps_as_before():
    col, obs, _, disc = _collect(False, steps=200)
    assert obs.shape[1] == col.agents["leader"].obs_dim
    assert (disc == 1.0).sum() > (disc == 0.0).sum()  # truncation and holds bootstrap


def _chain_agent(time_input: bool) -> DDPG:
    cfg = DDPGConfig(
        hidden=(32, 32),
        action="direction",
        gamma=1.0,
        time_input=time_input,
        critic_lr=1e-3,
        actor_lr=1e-5,
        target_rate=0.05,
        batch_size=64,
        memory_size=2000,
        learning_starts=64,
        updates_per_step=1,
        backend="numba",
    )
    return DDPG(2, cfg, seed=3)


@pytest.mark.parametrize("time_input", [True, False])
def test_gamma_one_is_finite_only_with_the_time_input(time_input):
    """A chain of ten decisions that never arrives, reward -1 each: with the time input Q is
    minus the decisions left (at most 10); bootstrapping at the cap lets it fall on."""
    agent = _chain_agent(time_input)
    rng = np.random.default_rng(0)
    n = 2000
    left = rng.integers(1, 11, n)  # decisions left before this one
    obs = rng.uniform(-0.5, 0.5, (n, 2)).astype(np.float32)
    nxt = rng.uniform(-0.5, 0.5, (n, 2)).astype(np.float32)
    raw = rng.normal(size=(n, 2)).astype(np.float32)
    if time_input:
        obs, nxt = with_time_left(obs, left / 10), with_time_left(nxt, (left - 1) / 10)
        disc = np.where(left == 1, 0.0, 1.0)
    else:
        disc = np.ones(n)  # the cap bootstraps (today's rule)
    agent.store(obs, raw, -np.ones(n), nxt, disc)
    for _ in range(3000):
        agent.train_step()
    with torch.no_grad():
        q = agent.critic(torch.from_numpy(obs), torch.from_numpy(agent.critic_input(raw)))
    q = q.numpy()
    if time_input:
        np.testing.assert_allclose(q, -left, atol=1.5)
    else:
        assert q.mean() < -30  # far below any return an episode of ten decisions can have


def test_widening_a_critic_adds_the_time_input_at_zero_weight():
    cfg = load_config("single_leader").leader_agent
    old = DDPG(4, cfg, seed=0)
    new_cfg = DDPGConfig(**{**cfg.__dict__, "time_input": True})
    state = old.critic.state_dict()
    feats = ("position", "sdf1")
    wide = widen_inputs(state, feats, feats, 4, old_time=False, new_time=True)
    w_old, w_new = state["net.0.weight"], wide["net.0.weight"]
    assert w_new.shape[1] == w_old.shape[1] + 1
    assert torch.equal(w_new[:, :4], w_old[:, :4]) and torch.equal(w_new[:, 5:], w_old[:, 4:])
    assert torch.count_nonzero(w_new[:, 4]) == 0
    new = DDPG(4, new_cfg, seed=1)
    new.critic.load_state_dict(wide)  # the shapes of a time_input critic
    with pytest.raises(CrestrlError, match="time left"):
        widen_inputs(wide, feats, feats, 4, old_time=True, new_time=False)
