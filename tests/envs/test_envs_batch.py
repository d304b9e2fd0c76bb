"""BatchEnv: grouped observations, same-step auto-reset, episode seeding equal to simulate."""

import numpy as np
import pytest

from crestrl.config import load_config
from crestrl.envs import BatchEnv
from crestrl.envs.task import direction_to_action
from crestrl.experiments import simulate
from crestrl.policies import GradientPolicy


def test_grouped_observations_and_shapes():
    env = BatchEnv("leaders_followers", 3, seed=0, overrides=["leaders.count=2"])
    obs = env.reset()
    assert list(obs) == ["leader", "follower"]
    assert obs["leader"].shape == (3, 2, 6) and obs["follower"].shape == (3, 15, 4)
    assert obs["leader"].dtype == np.float32
    obs, rew, cell_term, trunc, info = env.step(np.zeros((3, 17, 1)))
    assert rew.shape == cell_term.shape == (3, 17) and trunc.shape == (3,)
    keys = {"terminated", "ended", "final_obs", "episode_index", "arrival_step", "steps"}
    assert set(info) >= keys
    with pytest.raises(ValueError, match="shape"):
        env.step(np.zeros((3, 17, 2)))


def _gradient_actions(env, obs):
    """The gradient rule from the observations (single leader: features x, y, sdf1)."""
    return direction_to_action(obs["leader"][..., 2:4], env.config.env.action)


@pytest.mark.parametrize(
    ("scenario", "n_worlds", "k"), [("single_leader", 8, 20), ("leaders_cil", 3, 5)]
)
def test_episodes_equal_simulate_whatever_the_batch(scenario, n_worlds, k):
    cfg = load_config(scenario)
    ref = simulate(cfg, lambda w: GradientPolicy(w.w_local), k, seed=3)
    env = BatchEnv(cfg, n_worlds, seed=3)
    obs = env.reset()
    done: dict[int, tuple[int | None, ...]] = {}
    while not set(range(k)) <= set(done):
        obs, _, _, trunc, info = env.step(_gradient_actions(env, obs))
        assert not np.any(info["terminated"] & trunc)
        for ep in env.pop_finished():
            done[ep.episode] = ep.arrival_steps
    assert [list(done[i]) for i in range(k)] == ref.arrival_steps
    assert env.episodes_finished >= k


def test_same_step_auto_reset_and_episode_order():
    env = BatchEnv("single_leader", 3, seed=1, max_steps=4, action="direction")
    first = env.reset()
    np.testing.assert_array_equal(env.episode_index, [0, 1, 2])
    for _ in range(4):
        obs, _, cell_term, trunc, info = env.step(np.zeros((3, 1, 2)))
    assert trunc.all() and not info["terminated"].any() and not cell_term.any()
    np.testing.assert_array_equal(info["episode_index"], [0, 1, 2])
    np.testing.assert_array_equal(env.episode_index, [3, 4, 5])
    np.testing.assert_allclose(info["final_obs"]["leader"], first["leader"])  # never moved
    again = BatchEnv("single_leader", 6, seed=1).reset()["leader"]
    np.testing.assert_array_equal(obs["leader"], again[3:])  # episodes 3..5 of root 1
    assert [e.episode for e in env.pop_finished()] == [0, 1, 2]
    assert env.pop_finished() == []


def test_arrived_cells_are_not_paid_again():
    env = BatchEnv(
        "leaders_cil",
        1,
        overrides=[
            "leaders.count=2",
            "start.layout=explicit",
            "start.positions=[[5.0, 5.8], [1.0, 1.0]]",
        ],
        action="direction",
    )
    obs = env.reset()
    arrived_at = None
    for t in range(60):
        obs, rew, cell_term, _, _ = env.step(obs["leader"][..., 2:4])
        if cell_term[0, 0]:
            arrived_at = t
            assert rew[0, 0] == 0.0 and rew[0, 1] == -0.1
        elif arrived_at is not None:
            assert rew[0, 0] == 0.0 and rew[0, 1] == -0.1
    assert arrived_at is not None


@pytest.mark.parametrize("mode", ["SameStep", "NextStep"])
def test_an_env_loaded_from_its_state_goes_on_as_the_original(mode):
    """BatchEnv.state_dict: the worlds, their episode indices and the episode counter, so the
    loaded env starts the same episodes and steps the same worlds as the original."""

    def make():
        return BatchEnv("single_leader", 3, seed=2, max_steps=6, autoreset_mode=mode)

    a = make()
    obs_a = a.reset()
    for _ in range(6):  # every world ends (next-step mode: resets on the next step)
        obs_a, *_ = a.step(_gradient_actions(a, obs_a))
    b = make()
    b.reset(seed=9)  # other episodes, overwritten
    b.load_state_dict(a.state_dict())
    obs_b = b.observe(b.sensing)
    np.testing.assert_array_equal(obs_b["leader"], obs_a["leader"])
    for _ in range(10):
        obs_a, rew_a, _, _, info_a = a.step(_gradient_actions(a, obs_a))
        obs_b, rew_b, _, _, info_b = b.step(_gradient_actions(b, obs_b))
        np.testing.assert_array_equal(obs_b["leader"], obs_a["leader"])
        np.testing.assert_array_equal(rew_b, rew_a)
        np.testing.assert_array_equal(info_b["episode_index"], info_a["episode_index"])
    assert b.episodes_finished == a.episodes_finished
    with pytest.raises(ValueError, match="episode_index"):
        BatchEnv("single_leader", 2, seed=2).load_state_dict(a.state_dict())
