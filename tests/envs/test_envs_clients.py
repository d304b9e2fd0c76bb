"""What the RL libraries users bring ask of the envs: fork safety, PettingZoo conventions
(actions for departed agents, black death), TorchRL and SuperSuit, human rendering, spec JSON
round trips, action repeat and docstrings that match the info keys."""

from __future__ import annotations

import logging
import os
import subprocess
import sys
import textwrap

import gymnasium
import numpy as np
import pytest
from gymnasium.envs.registration import EnvSpec
from gymnasium.utils.performance import benchmark_render
from pettingzoo.test import parallel_api_test, render_test
from pettingzoo.utils.conversions import parallel_to_aec

import crestrl  # noqa: F401  (registers the env id)
from crestrl.config import load_config
from crestrl.drawing import render as render_module
from crestrl.envs import BatchEnv, CellsParallelEnv, SingleLeaderEnv, parallel_env
from crestrl.errors import ConfigError

ENV_ID = "crestrl/SingleLeader-v0"

# Two leaders without C3a, both driven left (the angle action 0 is psi = pi): leader_0 starts
# just right of the placode at (5, 5) and arrives in its first steps, leader_1 starts in the
# bottom-left corner and presses on the wall until the episode ends.
NEAR_AND_FAR = (
    "leaders.count=2",
    "start.layout=explicit",
    "start.positions=[[5.55, 5.0], [0.6, 0.6]]",
)


def _near_and_far(**kw):
    return parallel_env("leaders_cil", NEAR_AND_FAR, max_steps=kw.pop("max_steps", 40), **kw)


def _left(agents) -> dict[str, np.ndarray]:
    return {a: np.zeros(1, dtype=np.float32) for a in agents}


# ------------------------------------------------------------------------------ 1. fork safety

FORK_AFTER_STEP = textwrap.dedent(
    """
    import gymnasium as gym, numba, numpy as np
    import crestrl
    env = gym.make("crestrl/SingleLeader-v0")
    env.reset(seed=0)
    env.step(env.action_space.sample())  # runs numba's parallel kernels in this process
    vec = gym.make_vec("crestrl/SingleLeader-v0", num_envs=2, vectorization_mode="async")
    obs, _ = vec.reset(seed=1)
    obs, rew, term, trunc, _ = vec.step(vec.action_space.sample())
    vec.close()
    print("ok", numba.threading_layer(), obs.shape, rew.tolist())
    """
)


def test_async_vector_env_forks_after_a_step_in_the_parent():
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_THREADING_LAYER"}
    done = subprocess.run(
        [sys.executable, "-c", FORK_AFTER_STEP],
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
        check=False,
    )
    assert done.returncode == 0, done.stderr[-2000:]
    assert "Terminating" not in done.stderr
    ok, layer, *_ = done.stdout.split()
    assert ok == "ok" and layer != "omp"  # GNU OpenMP does not survive fork()
    assert "(2, 4)" in done.stdout and "-0.1" in done.stdout


# ------------------------------------------------------------------------------ 2. PettingZoo


def test_actions_for_agents_no_longer_live_are_ignored():
    env = _near_and_far()
    env.reset(seed=0)
    names = list(env.possible_agents)
    arrived_at = None
    for t in range(40):
        actions = _left(names)  # every possible agent, live or not
        obs, rew, term, trunc, info = env.step(actions)
        if "leader_0" not in env.agents and arrived_at is None:
            assert term["leader_0"] and info["leader_0"]["arrived"]
            arrived_at = t
        if not env.agents:
            break
        if arrived_at is not None and t > arrived_at:
            assert set(obs) == {"leader_1"} and set(rew) == {"leader_1"}
    assert arrived_at is not None and arrived_at < 10
    assert trunc["leader_1"] and env.world.step_count[0] == 40  # the whole episode ran


def test_missing_live_agents_and_unknown_names_are_refused():
    env = _near_and_far()
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"missing \['leader_1'\]"):
        env.step({"leader_0": np.zeros(1, np.float32)})
    with pytest.raises(ValueError, match="leader_9"):
        env.step({**_left(env.agents), "leader_9": np.zeros(1)})


def test_keep_arrived_holds_arrived_agents_until_the_episode_ends():
    env = _near_and_far(keep_arrived=True)
    env.reset(seed=0)
    held = None
    for _ in range(40):
        live = list(env.agents)
        obs, rew, term, trunc, info = env.step(_left(env.possible_agents))
        if not env.agents:
            break
        assert env.agents == list(env.possible_agents)  # nobody leaves before the end
        assert not any(term.values()) and not any(trunc.values())
        if info["leader_0"]["arrived"]:
            if held is None:
                held = obs["leader_0"].copy()
            else:
                assert rew["leader_0"] == 0.0
                np.testing.assert_array_equal(obs["leader_0"], held)
        assert rew["leader_1"] == pytest.approx(-0.1)
        assert set(obs) == set(live)
    assert held is not None
    assert term == {"leader_0": True, "leader_1": False}
    assert trunc == {"leader_0": False, "leader_1": True}


def test_parallel_api_test_passes_with_keep_arrived():
    parallel_api_test(_near_and_far(keep_arrived=True), num_cycles=60)


def test_torchrl_pettingzoo_wrapper_runs_whole_episodes():
    pytest.importorskip("torchrl", reason="TorchRL is optional (the 'clients' extra)")
    from torchrl.envs.libs.pettingzoo import PettingZooWrapper

    env = PettingZooWrapper(env=_near_and_far(max_steps=30), use_mask=True, done_on_any=False)
    (group,) = env.group_map
    key = (group, "action")

    def left(td):
        return td.set(key, env.full_action_spec[key].zero())

    td = env.rollout(100, policy=left, break_when_any_done=False, break_when_all_done=True)
    assert td.batch_size[0] == 30  # every step of the episode, past leader_0's arrival
    mask = td[group, "mask"].numpy().reshape(30, 2)
    assert mask[0].all() and not mask[-1, 0] and mask[-1, 1]


def test_supersuit_vector_env_runs_past_the_first_arrival_with_keep_arrived():
    ss = pytest.importorskip("supersuit", reason="SuperSuit is optional (the 'clients' extra)")
    venv = ss.pettingzoo_env_to_vec_env_v1(_near_and_far(max_steps=30, keep_arrived=True))
    venv.reset(seed=0)
    dones = []
    for _ in range(30):
        _, _, term, trunc, _ = venv.step(np.zeros((2, 1), dtype=np.float32))
        dones.append(np.asarray(term) | np.asarray(trunc))
    dones = np.array(dones)
    assert not dones[:-1].any() and dones[-1].all()  # one whole episode for both agents


# ------------------------------------------------------------------------------ 3. rendering


@pytest.fixture
def headless(monkeypatch):
    if render_module.interactive_backend():
        pytest.skip("an interactive matplotlib backend is active")
    monkeypatch.setattr(render_module.HumanWindow, "warned", False)


def test_human_mode_draws_on_reset_and_step_and_says_once_it_is_headless(headless, caplog):
    with caplog.at_level(logging.WARNING, logger="crestrl.envs"):
        env = gymnasium.make(ENV_ID, render_mode="human")
        env.reset(seed=0)
        env.step(env.action_space.sample())
        assert env.render() is None
        other = parallel_env("leaders_cil", render_mode="human", max_steps=5)
        other.reset(seed=0)
        assert other.render() is None
    notes = [r for r in caplog.records if "render_mode='human'" in r.getMessage()]
    assert len(notes) == 1 and "Agg" in notes[0].getMessage()
    window = env.unwrapped._view.window
    assert window is not None and window._image.get_array().shape == (400, 400, 3)
    env.close()
    other.close()
    assert env.unwrapped._view.window is None


def test_benchmark_render_on_a_fresh_env_and_after_reset():
    env = gymnasium.make(ENV_ID, render_mode="rgb_array")
    assert benchmark_render(env, target_duration=0) > 0  # before any reset: the field only
    blank = env.render()
    env.reset(seed=0)
    assert benchmark_render(env, target_duration=0) > 0
    frame = env.render()
    assert frame.shape == blank.shape == (400, 400, 3) and not np.array_equal(frame, blank)
    with pytest.raises(RuntimeError, match="reset"):
        gymnasium.make(ENV_ID).step(np.zeros(1, np.float32))  # still refused before reset


def test_pettingzoo_render_test_passes(headless):
    def env_fn(render_mode=None):
        return parallel_to_aec(
            parallel_env("leaders_cil", ("leaders.count=2",), render_mode, max_steps=20)
        )

    render_test(env_fn)


def test_unknown_render_mode_names_the_supported_ones():
    with pytest.raises(ValueError, match="human, rgb_array"):
        SingleLeaderEnv(render_mode="ansi")
    with pytest.raises(ValueError, match="human, rgb_array"):
        parallel_env(render_mode="ansi")


# ------------------------------------------------------------------------------ 5. spec, docs


def test_spec_json_round_trip_with_a_config_argument():
    cfg = load_config("single_leader", ["episode.max_steps=77", "env.action=direction"])
    env = gymnasium.make(ENV_ID, config=cfg)
    again = gymnasium.make(EnvSpec.from_json(env.spec.to_json()))
    assert again.unwrapped.config == cfg
    assert again.spec.to_json() == env.spec.to_json()
    o1, _ = env.reset(seed=3)
    o2, _ = again.reset(seed=3)
    np.testing.assert_array_equal(o1, o2)


@pytest.mark.parametrize("cls", [SingleLeaderEnv, CellsParallelEnv])
def test_docstrings_name_the_info_keys_the_envs_return(cls):
    env = cls() if cls is SingleLeaderEnv else parallel_env("leaders_cil", max_steps=5)
    _, info = env.reset(seed=0)
    keys = set(info) if cls is SingleLeaderEnv else set(next(iter(info.values())))
    doc = cls.__doc__ or ""
    for key in keys:
        assert f"``{key}``" in doc, key
    assert "``episode``" not in doc  # the key is episode_index


# ------------------------------------------------------------------------------ action repeat


def test_action_repeat_holds_the_action_and_sums_the_rewards():
    held = SingleLeaderEnv(action="direction", action_repeat=4)
    plain = SingleLeaderEnv(action="direction")
    o_held, _ = held.reset(seed=11)
    plain.reset(seed=11)
    a = np.array([0.3, -1.0], dtype=np.float32)
    total = 0.0
    for _ in range(4):
        o_plain, r, *_ = plain.step(a)
        total += r
    o_held, r_held, _, _, info = held.step(a)
    np.testing.assert_array_equal(o_held, o_plain)
    assert r_held == pytest.approx(total) and info["step"] == 4


def test_action_repeat_stops_at_the_end_of_the_episode():
    env = SingleLeaderEnv(action="direction", action_repeat=7, max_steps=10)
    env.reset(seed=0)
    env.step(np.zeros(2, np.float32))
    _, r, term, trunc, info = env.step(np.zeros(2, np.float32))
    assert trunc and not term and info["step"] == 10 and r == pytest.approx(-0.3)


def test_action_repeat_in_batch_and_parallel_envs_matches_single_steps():
    held = BatchEnv("leaders_cil", 2, seed=4, action_repeat=3, keep_finished=False)
    plain = BatchEnv("leaders_cil", 2, seed=4, keep_finished=False)
    held.reset()
    plain.reset()
    a = np.random.default_rng(0).uniform(-1, 1, (2, 10, 1))
    total = sum(plain.step(a)[1] for _ in range(3))
    r = held.step(a)[1]
    np.testing.assert_allclose(r, total)
    np.testing.assert_array_equal(held.world.positions, plain.world.positions)
    env = parallel_env("leaders_cil", action_repeat=3)
    env.reset(seed=0)
    env.step({n: np.zeros(1, np.float32) for n in env.agents})
    assert env.world.step_count[0] == 3


@pytest.mark.parametrize("value", ["0", "1001", "2.5"])
def test_action_repeat_is_validated_like_every_key(value):
    with pytest.raises(ConfigError, match="action_repeat"):
        load_config("single_leader", [f"env.action_repeat={value}"])
