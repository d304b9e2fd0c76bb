"""DDPG learns a tiny problem: a contextual bandit over directions.

Each context is a random unit vector g (the "gradient"), observed as (g_x, g_y, 0, 0); the
reward of a direction d is -angle(d, g)^2 and gamma = 0 (the paper's follower setting: the
critic only has to learn the immediate reward). Everything else is the paper's default: 64-128-64
networks, Adam 1e-4 for both, OU noise 0.15 / 0.2, minibatch 64, one update per env step of 64
contexts. After 1,500 updates the deterministic policy is scored on 2,000 fresh contexts.

Measured on the development machine (1,500 updates, about 5 s each; mean error, then the mean
error of the worst 30-degree sector of target directions):
- action "direction", seeds 0-3: 4.0-5.6 degrees; worst sector 9.5-13.6 degrees.
- action "angle", seeds 0-3: 11.1-17.2 degrees; worst sector 23.7-49.9 degrees. The learned
  a(g) must jump from +1 to -1 somewhere on the circle (psi = pi (a + 1) wraps,
  docs/model/agents.md 2.9 and docs/model/measured.md 2.16); the actor puts that jump at a
  seed-dependent place, saturates tanh on a plateau beside it (one psi for a whole range of
  targets) and errs most there.
"""

import numpy as np
import pytest

from crestrl.agents import DDPG, DDPGConfig

UPDATES = 1500
BATCH = 64


def _angle_error(d, g):
    """Unsigned angle (rad) between the rows of d and g, (B,)."""
    cross = d[:, 0] * g[:, 1] - d[:, 1] * g[:, 0]
    return np.abs(np.arctan2(cross, (d * g).sum(axis=1)))


def _contexts(rng, n):
    theta = rng.uniform(0.0, 2 * np.pi, n)
    g = np.stack((np.cos(theta), np.sin(theta)), axis=1)
    return np.concatenate((g, np.zeros((n, 2))), axis=1).astype(np.float32), g, theta


def _train(action, seed=0, backend="torch"):
    cfg = DDPGConfig(
        action=action,
        gamma=0.0,
        learning_starts=4 * BATCH,
        batch_size=BATCH,
        memory_size=10000,
        backend=backend,
    )
    agent = DDPG(4, cfg, seed=seed)
    rng = np.random.default_rng(seed + 1000)
    while agent.updates < UPDATES:
        obs, g, _ = _contexts(rng, BATCH)
        raw, directions = agent.act(obs, explore=True)
        reward = -(_angle_error(directions, g) ** 2)
        # One-step episodes: every transition terminates, so the critic target is the reward.
        agent.store(obs, raw, reward, obs, agent.discount(np.ones(BATCH), np.ones(BATCH, bool)))
        agent.train_step()
    obs, g, theta = _contexts(rng, 2000)
    err = np.degrees(_angle_error(agent.policy_directions(obs), g))
    sector = (np.degrees(theta) // 30).astype(int)
    worst = max(err[sector == k].mean() for k in range(12) if np.any(sector == k))
    return float(err.mean()), float(worst)


@pytest.mark.parametrize("backend", ["torch", "numba"])
def test_direction_action_learns_the_bandit(backend):
    mean, worst = _train("direction", backend=backend)
    print(f"direction, {backend}: mean {mean:.1f} deg, worst 30-degree sector {worst:.1f} deg")
    assert mean < 15.0
    assert worst < 25.0  # no wrap: no sector of target directions is left behind


@pytest.mark.parametrize("backend", ["torch", "numba"])
def test_angle_action_learns_the_bandit_more_loosely(backend):
    mean, worst = _train("angle", backend=backend)
    print(f"angle, {backend}: mean {mean:.1f} deg, worst 30-degree sector {worst:.1f} deg")
    # Looser bound: the paper's parameterisation cannot be continuous around the circle.
    assert mean < 30.0


@pytest.mark.parametrize("action", ["angle", "direction"])
def test_untrained_policy_is_far_off(action):
    # The reference point for the thresholds above: before learning the error is ~90 degrees.
    agent = DDPG(4, DDPGConfig(action=action), seed=0)
    obs, g, _ = _contexts(np.random.default_rng(0), 2000)
    err = np.degrees(_angle_error(agent.policy_directions(obs), g)).mean()
    assert 60.0 < err < 120.0
