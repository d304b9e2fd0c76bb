"""The agent-based direction rule and the cell weights, written once and used alike."""

import numpy as np

from crestrl.config import load_config
from crestrl.policies import GradientPolicy
from crestrl.policies.learned import LearnedPolicy
from crestrl.policies.rules import gradient_directions
from crestrl.seeding import episode_generators
from crestrl.world import World, cell_weights


def test_gradient_directions_weigh_the_two_unit_cues():
    sdf1 = np.array([[[1.0, 0.0], [1.0, 0.0], [1.0, 0.0], [1.0, 0.0]]])
    c3a = np.array([[[0.0, 1.0], [0.0, 1.0], [0.0, 1.0], [-1.0, 0.0]]])
    w = np.array([0.0, 1.0, 0.5, 0.5])
    out = gradient_directions(sdf1, c3a, w)
    np.testing.assert_allclose(out[0, 0], [1.0, 0.0])  # w = 0: Sdf1 only
    np.testing.assert_allclose(out[0, 1], [0.0, 1.0])  # w = 1: C3a only
    np.testing.assert_allclose(out[0, 2], [2**-0.5, 2**-0.5])  # renormalised sum
    np.testing.assert_array_equal(out[0, 3], [0.0, 0.0])  # opposite cues cancel: no drive


def test_cell_weights_are_the_worlds_and_the_learned_policys():
    cfg = load_config("leaders_followers_leader_c3a")
    w = cell_weights(cfg)
    assert w.shape == (cfg.n_cells,)
    assert (w[: cfg.leaders.count] == cfg.leaders.w_local).all()
    assert (w[cfg.leaders.count :] == cfg.followers.w_local).all()
    np.testing.assert_array_equal(World(cfg, 1).w_local, w)
    np.testing.assert_array_equal(LearnedPolicy(cfg, {}).w_local, w)


def test_learned_policy_without_learners_follows_the_rule():
    cfg = load_config("leaders_followers_leader_c3a")
    world = World(cfg, 2)
    world.reset([episode_generators(cfg.seed, k)[0] for k in range(2)])
    for _ in range(5):
        s = world.sense()
        world.step(GradientPolicy(world.w_local).act(s), s)
    s = world.sense()
    expected = GradientPolicy(world.w_local).act(s)
    assert np.abs(expected).sum() > 0  # some cell is driven
    np.testing.assert_array_equal(LearnedPolicy(cfg, {}).act(s), expected)
