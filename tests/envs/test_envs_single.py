"""The Gymnasium single-leader env: API checker, seeding against simulate, episode end, render."""

import subprocess
import sys
import warnings

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import crestrl  # noqa: F401  (registers the env id)
from crestrl.config import load_config
from crestrl.envs import SingleLeaderEnv
from crestrl.envs.task import direction_to_action
from crestrl.errors import ConfigError
from crestrl.experiments import simulate
from crestrl.policies import GradientPolicy

ENV_ID = "crestrl/SingleLeader-v0"


@pytest.mark.parametrize("action", ["angle", "direction"])
def test_gymnasium_checker_passes_without_warnings(action):
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        env = gymnasium.make(ENV_ID, action=action)
        check_env(env.unwrapped)
        env.close()
    assert [str(w.message) for w in caught] == []


def test_spaces_follow_the_paper():
    env = gymnasium.make(ENV_ID)
    assert env.observation_space == gymnasium.spaces.Box(
        np.array([-0.5, -0.5, -1, -1], dtype=np.float32),
        np.array([0.5, 0.5, 1, 1], dtype=np.float32),
        dtype=np.float32,
    )
    assert env.action_space == gymnasium.spaces.Box(-1.0, 1.0, (1,), dtype=np.float32)
    env2 = gymnasium.make(ENV_ID, action="direction", observation=["sdf1"])
    assert env2.action_space.shape == (2,) and env2.observation_space.shape == (2,)


def test_shortcuts_and_overrides_reach_the_config():
    env = gymnasium.make(ENV_ID, max_steps=500, overrides=["physics.force_gain=0.3"])
    cfg = env.unwrapped.config
    assert cfg.episode.max_steps == 500 and cfg.physics.force_gain == 0.3
    with pytest.raises(ConfigError, match="one NC cell"):
        SingleLeaderEnv("leaders_cil")
    with pytest.raises(TypeError, match="max_step"):
        SingleLeaderEnv(max_step=3)  # type: ignore[call-arg]


def _run_gradient(env, seed, episodes, mode):
    """Drive the env with the gradient rule computed from its own (float32) observations."""
    steps = []
    for k in range(episodes):
        obs, info = env.reset(seed=seed) if k == 0 else env.reset()
        assert info["episode_index"] == k
        while True:
            obs, _, terminated, truncated, info = env.step(
                direction_to_action(obs[2:4], mode).astype(np.float32)
            )
            if terminated or truncated:
                break
        steps.append(info["arrival_step"] if terminated else None)
    return steps


@pytest.mark.parametrize("mode", ["angle", "direction"])
def test_gradient_policy_through_the_env_replays_simulate(mode):
    cfg = load_config("single_leader")
    ref = simulate(cfg, lambda w: GradientPolicy(w.w_local), 20, seed=7)
    expected = [e.arrival_steps[0] for e in ref.episodes]
    env = gymnasium.make(ENV_ID, action=mode)
    assert _run_gradient(env, 7, 20, mode) == expected
    # The numbers themselves: the paper's ~160-step scale (mean 163.8 over 10,000 starts).
    assert expected[:5] == [153, 176, 179, 207, 16]


def test_reward_is_minus_point_one_per_step_and_zero_on_arrival():
    env = SingleLeaderEnv(action="direction")
    obs, _ = env.reset(seed=3)
    total, n = 0.0, 0
    while True:
        obs, r, terminated, truncated, info = env.step(obs[2:4].copy())
        total += r
        n += 1
        assert r == (0.0 if terminated else -0.1)
        if terminated or truncated:
            break
    assert terminated and not truncated and info["arrival_step"] == n
    assert total == pytest.approx(-0.1 * (n - 1))


def test_truncation_at_max_steps_is_not_termination():
    env = SingleLeaderEnv(max_steps=25, action="direction")
    env.reset(seed=0)
    flags = []
    for _ in range(25):
        _, r, terminated, truncated, info = env.step(np.zeros(2, dtype=np.float32))
        flags.append((terminated, truncated))
        assert r == -0.1
    assert flags[-1] == (False, True) and all(f == (False, False) for f in flags[:-1])
    assert info == {"episode_index": 0, "step": 25, "arrival_step": -1}
    with pytest.raises(RuntimeError, match="reset"):
        env.step(np.zeros(2, dtype=np.float32))


def test_seeding_episode_indices_and_unseeded_reproducibility():
    env = SingleLeaderEnv()
    a, _ = env.reset(seed=11)
    b, info = env.reset()
    assert info["episode_index"] == 1 and not np.array_equal(a, b)
    c, info = env.reset(options={"episode": 1})
    assert info["episode_index"] == 1 and np.array_equal(b, c)
    d, _ = env.reset(seed=11)
    assert np.array_equal(a, d)
    # Without a seed the root comes from np_random: two unseeded envs differ.
    e1, e2 = SingleLeaderEnv(), SingleLeaderEnv()
    assert not np.array_equal(e1.reset()[0], e2.reset()[0])


def test_rgb_array_render_is_a_picture():
    env = gymnasium.make(ENV_ID, render_mode="rgb_array")
    env.reset(seed=0)
    frame = env.render()
    assert frame.dtype == np.uint8 and frame.ndim == 3 and frame.shape[2] == 3
    assert frame.min() < frame.max()
    assert len(np.unique(frame.reshape(-1, 3), axis=0)) > 20  # a heat map, not a flat fill
    env.close()


def test_importing_crestrl_registers_the_env_and_stays_cheap():
    code = (
        "import sys, gymnasium, crestrl; "
        "assert 'crestrl/SingleLeader-v0' in gymnasium.registry; "
        "assert not {'matplotlib', 'numba', 'pettingzoo'} & set(sys.modules), sys.modules.keys()"
    )
    subprocess.run([sys.executable, "-c", code], check=True)
