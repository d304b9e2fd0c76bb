"""The Gymnasium vector env over BatchEnv: spaces, both auto-reset modes, seeding vs simulate."""

import gymnasium
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode

import crestrl  # noqa: F401  (registers the env id)
from crestrl.config import load_config
from crestrl.envs import SingleLeaderVectorEnv
from crestrl.envs.task import direction_to_action
from crestrl.experiments import simulate
from crestrl.policies import GradientPolicy

ENV_ID = "crestrl/SingleLeader-v0"


def _make(n=8, **kw):
    return gymnasium.make_vec(ENV_ID, num_envs=n, vectorization_mode="vector_entry_point", **kw)


def test_make_vec_builds_the_batched_env_with_single_spaces():
    envs = _make(64)
    assert isinstance(envs, SingleLeaderVectorEnv)
    assert envs.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP  # Gymnasium's default
    single = gymnasium.make(ENV_ID)
    assert envs.single_observation_space == single.observation_space
    assert envs.single_action_space == single.action_space
    assert envs.observation_space.shape == (64, 4) and envs.action_space.shape == (64, 1)
    obs, info = envs.reset(seed=0)
    assert obs in envs.observation_space
    np.testing.assert_array_equal(info["episode_index"], np.arange(64))
    obs, rew, term, trunc, info = envs.step(envs.action_space.sample())
    assert obs.shape == (64, 4) and obs.dtype == np.float32
    assert rew.shape == (64,) and term.dtype == np.bool_ and trunc.dtype == np.bool_
    np.testing.assert_array_equal(rew, -0.1)


@pytest.mark.parametrize("mode", ["angle", "direction"])
def test_gradient_policy_through_vector_env_replays_simulate(mode):
    k_episodes, seed = 20, 7
    ref = simulate(
        load_config("single_leader"), lambda w: GradientPolicy(w.w_local), k_episodes, seed
    )
    expected = {k: e.arrival_steps[0] for k, e in enumerate(ref.episodes)}
    envs = _make(8, action=mode, autoreset_mode=AutoresetMode.SAME_STEP)
    obs, _ = envs.reset(seed=seed)
    got: dict[int, int] = {}
    while not set(range(k_episodes)) <= set(got):
        obs, rew, term, trunc, info = envs.step(direction_to_action(obs[:, 2:4], mode))
        assert not np.any(term & trunc)
        for b in np.flatnonzero(term | trunc):
            assert info["_final_obs"][b] and info["final_obs"][b].shape == (4,)
            last = {k: v[b] for k, v in info["final_info"].items() if not k.startswith("_")}
            assert rew[b] == (0.0 if term[b] else -0.1)  # 0 on the arriving step
            got[int(last["episode_index"])] = int(last["arrival_step"])
        # As in Gymnasium's own vector envs, the keys appear only in steps where a box ended.
        np.testing.assert_array_equal(info.get("_final_obs", False), term | trunc)
    assert {k: got[k] for k in range(k_episodes)} == expected


def test_gradient_policy_replays_simulate_in_next_step_mode():
    k_episodes, seed = 12, 3
    ref = simulate(
        load_config("single_leader"), lambda w: GradientPolicy(w.w_local), k_episodes, seed
    )
    expected = {k: e.arrival_steps[0] for k, e in enumerate(ref.episodes)}
    envs = _make(4, action="direction")
    obs, info = envs.reset(seed=seed)
    index = info["episode_index"].copy()
    ended = np.zeros(4, dtype=bool)
    got: dict[int, int] = {}
    while not set(range(k_episodes)) <= set(got):
        obs, rew, term, trunc, info = envs.step(direction_to_action(obs[:, 2:4], "direction"))
        # A box that ended in the last step is reset now: no reward, no end, a new index.
        assert not np.any((term | trunc) & ended)
        np.testing.assert_array_equal(rew[ended], 0.0)
        assert np.all(info["episode_index"][ended] > index[ended])
        assert "final_obs" not in info
        for b in np.flatnonzero(term):
            got[int(index[b])] = int(envs.batch.world.arrival_step[b, 0])
        ended = term | trunc
        index = info["episode_index"].copy()
    assert {k: got[k] for k in range(k_episodes)} == expected


def test_same_step_reset_returns_the_next_episode():
    envs = _make(2, max_steps=3, action="direction", autoreset_mode="SameStep")
    obs0, _ = envs.reset(seed=5)
    for _ in range(3):
        obs, _, term, trunc, info = envs.step(np.zeros((2, 2)))
    assert trunc.all() and not term.any()
    np.testing.assert_array_equal(info["episode_index"], [2, 3])
    # The cells never moved, so the final observations are the starts of episodes 0 and 1.
    np.testing.assert_allclose(np.stack(info["final_obs"]), obs0)
    assert not np.allclose(obs, obs0)
    np.testing.assert_array_equal(info["final_info"]["step"], [3, 3])


def test_seeded_vector_env_is_deterministic_and_matches_the_single_env():
    a, b = _make(4), _make(4)
    oa, _ = a.reset(seed=9)
    ob, _ = b.reset(seed=9)
    np.testing.assert_array_equal(oa, ob)
    single = gymnasium.make(ENV_ID)
    starts = [single.reset(seed=9)[0]] + [single.reset()[0] for _ in range(3)]
    np.testing.assert_array_equal(oa, np.stack(starts))


def test_next_step_reset_returns_the_next_episodes_start():
    envs = _make(2, max_steps=3, action="direction")
    obs0, _ = envs.reset(seed=5)
    for _ in range(3):
        obs, _, term, trunc, _ = envs.step(np.zeros((2, 2)))
    assert trunc.all() and not term.any()
    np.testing.assert_allclose(obs, obs0)  # the last observation: the cells never moved
    obs, rew, term, trunc, info = envs.step(np.ones((2, 2)))  # ignored: this step resets
    assert not (term.any() or trunc.any()) and np.all(rew == 0.0)
    np.testing.assert_array_equal(info["episode_index"], [2, 3])
    single = gymnasium.make(ENV_ID)
    starts = [single.reset(seed=5, options={"episode": k})[0] for k in (2, 3)]
    np.testing.assert_array_equal(obs, np.stack(starts))


def test_gymnasium_vector_wrappers_accept_the_next_step_mode():
    from gymnasium.wrappers.vector import NormalizeObservation, RecordEpisodeStatistics

    envs = RecordEpisodeStatistics(NormalizeObservation(_make(3, max_steps=4, action="direction")))
    envs.reset(seed=1)
    lengths: list[int] = []
    for _ in range(10):
        _, _, _, _, info = envs.step(envs.action_space.sample())
        if "episode" in info:
            lengths += [int(x) for x in info["episode"]["l"][info["_episode"]]]
    assert len(lengths) == 6 and set(lengths) == {4}


def test_unsupported_autoreset_mode_is_refused():
    with pytest.raises(ValueError, match="autoreset_mode"):
        _make(2, autoreset_mode=AutoresetMode.DISABLED)
    with pytest.raises(ValueError, match="autoreset_mode"):
        _make(2, autoreset_mode="sometimes")
