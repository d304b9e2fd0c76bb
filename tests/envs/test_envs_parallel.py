"""The PettingZoo env of the multi-cell scenarios: API checkers, arrivals, rewards, parity."""

import warnings

import numpy as np
import pytest
from pettingzoo.test import parallel_api_test, parallel_seed_test

from crestrl.envs import SingleLeaderEnv, parallel_env
from crestrl.world import ARRIVED, REMOVED

# The bundled scenarios with their full cell counts; only the step cap is lowered so the 1,000
# checker cycles span several episodes (random actions rarely reach the placode in time).
CHECKED = {
    "leaders_cil": ["episode.max_steps=300"],
    "leaders_coa": ["episode.max_steps=200"],
    "leaders_followers": ["episode.max_steps=200"],
}


@pytest.mark.parametrize("name", list(CHECKED))
def test_pettingzoo_api_and_seed_tests_pass(name):
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        parallel_api_test(parallel_env(name, CHECKED[name]), num_cycles=1000)
        parallel_seed_test(lambda: parallel_env(name, CHECKED[name]))
    assert [str(w.message) for w in caught] == []


def test_agents_and_spaces():
    env = parallel_env("leaders_followers")
    assert env.possible_agents == [f"leader_{i}" for i in range(5)] + [
        f"follower_{i}" for i in range(15)
    ]
    assert env.observation_space("leader_0").shape == (6,)
    assert env.observation_space("follower_3").shape == (4,)
    assert env.action_space("follower_3").shape == (1,)
    assert env.action_space("leader_1") is env.action_space("leader_1")
    obs, infos = env.reset(seed=0)
    assert set(obs) == set(infos) == set(env.possible_agents) == set(env.agents)
    assert all(obs[a] in env.observation_space(a) for a in env.agents)
    with pytest.raises(ValueError, match="missing"):
        env.step({"leader_0": np.zeros(1)})
    with pytest.raises(TypeError, match="max_step"):
        parallel_env("leaders_cil", max_step=3)


def test_one_leader_parallel_env_equals_the_gymnasium_env():
    par = parallel_env("leaders_cil", ["leaders.count=1"])
    gym = SingleLeaderEnv()
    rng = np.random.default_rng(1)
    for episode in range(2):
        seed = 4 if episode == 0 else None
        po, _ = par.reset(seed=seed)
        go, _ = gym.reset(seed=seed)
        np.testing.assert_array_equal(po["leader_0"], go)
        for _ in range(150):
            a = rng.uniform(-1, 1, size=1).astype(np.float32)
            po, pr, pterm, ptrunc, _ = par.step({"leader_0": a})
            go, gr, gterm, gtrunc, _ = gym.step(a)
            np.testing.assert_array_equal(po["leader_0"], go)
            assert pr["leader_0"] == gr
            assert (pterm["leader_0"], ptrunc["leader_0"]) == (gterm, gtrunc)


def _drive_to_arrival(rule):
    """Three leaders placed near the placode, driven along their (observed) Sdf1 gradient."""
    env = parallel_env(
        "leaders_cil",
        [
            "leaders.count=3",
            "start.layout=explicit",
            "start.positions=[[5.0, 6.2], [3.8, 5.0], [2.0, 2.0]]",
            f"arrival.rule={rule}",
        ],
        action="direction",
    )
    obs, _ = env.reset(seed=0)
    log = []
    while env.agents:
        before = list(env.agents)
        obs, rew, term, trunc, info = env.step({a: obs[a][2:4] for a in env.agents})
        assert set(obs) == set(rew) == set(term) == set(trunc) == set(info) == set(before)
        assert not any(term[a] and trunc[a] for a in before)
        for a in before:
            assert rew[a] == (0.0 if term[a] else -0.1)
            assert (a in env.agents) == (not term[a] and not trunc[a])
        log.append((before, term, info))
    return env, log


@pytest.mark.parametrize("rule", ["remove", "stay"])
def test_arrived_cells_leave_the_agents(rule):
    env, log = _drive_to_arrival(rule)
    arrivals = {a: info[a]["arrival_step"] for _, term, info in log for a in term if term[a]}
    assert set(arrivals) == {"leader_0", "leader_1", "leader_2"}
    assert (
        arrivals["leader_0"] < arrivals["leader_2"] and arrivals["leader_1"] < arrivals["leader_2"]
    )
    state = REMOVED if rule == "remove" else ARRIVED
    assert np.all(env.world.states[0, :3] == state)


def test_stay_rule_keeps_the_arrived_cell_in_place():
    env = parallel_env(
        "leaders_cil",
        [
            "leaders.count=2",
            "start.layout=explicit",
            "start.positions=[[5.0, 5.8], [2.0, 2.0]]",
            "arrival.rule=stay",
        ],
        action="direction",
    )
    obs, _ = env.reset(seed=0)
    while "leader_0" in env.agents:
        obs, *_ = env.step({a: obs[a][2:4] for a in env.agents})
    frozen = env.world.cell_positions[0, 0].copy()
    for _ in range(20):
        obs, *_ = env.step({"leader_1": obs["leader_1"][2:4]})
    np.testing.assert_array_equal(env.world.cell_positions[0, 0], frozen)


def test_max_steps_truncates_every_remaining_agent():
    env = parallel_env("leaders_cil", max_steps=5)
    env.reset(seed=0)
    for t in range(5):
        _, _, term, trunc, _ = env.step({a: np.zeros(1) for a in env.agents})
        assert not any(term.values())
        assert all(trunc.values()) == (t == 4)
    assert env.agents == []
    with pytest.raises(RuntimeError, match="reset"):
        env.step({})


def test_coa_leader_reward_mixes_local_and_step_rewards():
    env = parallel_env(
        "leaders_coa",
        [
            "leaders.count=3",
            "start.layout=explicit",
            "start.positions=[[2.0, 2.0], [3.2, 2.0], [2.0, 3.2]]",  # close: C3a arrives soon
        ],
        action="direction",
    )
    obs, _ = env.reset(seed=2)
    w, r_perp = 0.3, np.exp(-((np.pi / 2) ** 2)) - 1
    # Fields start at zero: no C3a cue on the first step, so R_local = 0.
    obs, rew, *_ = env.step({a: np.array([1.0, 0.0]) for a in env.agents})
    assert rew == pytest.approx(dict.fromkeys(env.agents, (1 - w) * -0.1))
    for _ in range(5):
        c3a = {a: obs[a][4:6].astype(np.float64) for a in env.agents}
        assert all(np.hypot(*c) > 0.99 for c in c3a.values())  # a cue now
        perp = {a: np.array([-c[1], c[0]]) for a, c in c3a.items()}
        obs, rew, *_ = env.step(perp)
        assert rew == pytest.approx(dict.fromkeys(env.agents, w * r_perp + (1 - w) * -0.1))


def test_follower_reward_is_the_local_reward_only():
    env = parallel_env(
        "leaders_followers",
        ["leaders.count=1", "followers.count=3", "episode.max_steps=50"],
        action="direction",
    )
    obs, _ = env.reset(seed=1)
    obs, *_ = env.step({a: np.array([0.0, 1.0]) for a in env.agents})
    followers = [a for a in env.agents if a.startswith("follower")]
    along = {a: obs[a][2:4] if a in followers else np.array([0.0, 1.0]) for a in env.agents}
    _, rew, *_ = env.step(along)
    for a in followers:
        assert rew[a] == pytest.approx(0.0, abs=1e-10)  # along its C3a: best local reward
    obs, *_ = env.step(along)
    opposite = {a: -obs[a][2:4] if a in followers else np.array([0.0, 1.0]) for a in env.agents}
    _, rew, *_ = env.step(opposite)
    for a in followers:
        assert rew[a] == pytest.approx(np.exp(-(np.pi**2)) - 1, abs=1e-6)


def test_rgb_array_render_of_the_followers_scenario():
    env = parallel_env("leaders_followers", render_mode="rgb_array")
    env.reset(seed=0)
    frame = env.render()
    assert frame is not None and frame.dtype == np.uint8 and frame.shape[2] == 3
    assert frame.min() < frame.max()
    env.close()
