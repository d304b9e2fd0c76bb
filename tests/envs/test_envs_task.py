"""The task functions: features, observation, action mapping and the paper's rewards."""

import numpy as np
import pytest

from crestrl.config import load_config
from crestrl.envs import task
from crestrl.world import World


def test_default_features_follow_what_guidance_and_reward_need():
    assert task.features_for(load_config("single_leader")) == [("position", "sdf1")]
    coa = task.features_for(load_config("leaders_coa"))
    assert coa == [("position", "sdf1", "c3a")] * 10
    lf = task.features_for(load_config("leaders_followers"))
    assert lf[:5] == [("position", "sdf1", "c3a")] * 5
    assert lf[5:] == [("position", "c3a")] * 15
    groups = task.feature_groups(load_config("leaders_followers"))
    assert [(g.name, g.start, g.stop, g.dim) for g in groups] == [
        ("leader", 0, 5, 6),
        ("follower", 5, 20, 4),
    ]


def test_configured_observation_applies_to_every_cell():
    cfg = load_config("leaders_followers", ["env.observation=['c3a', 'position']"])
    assert set(task.features_for(cfg)) == {("c3a", "position")}


def test_observation_rescales_position_and_passes_unit_gradients():
    cfg = load_config("single_leader")
    w = World(cfg)
    s = w.reset(positions=np.array([[2.5, 7.5]]))
    obs = task.observe(s, ("position", "sdf1", "c3a"), cfg.box.size)
    assert obs.dtype == np.float32 and obs.shape == (1, 1, 6)
    np.testing.assert_allclose(obs[0, 0, :2], [-0.25, 0.25])
    np.testing.assert_allclose(obs[0, 0, 2:4], s.sdf1[0, 0], rtol=1e-6)
    # The Sdf1 gradient points at the central placode.
    np.testing.assert_allclose(obs[0, 0, 2:4], np.array([1.0, -1.0]) / np.sqrt(2), atol=0.02)
    assert np.all(obs[0, 0, 4:] == 0.0)  # C3a disabled: no cue
    lo, hi = task.feature_bounds(("position", "sdf1", "c3a"))
    np.testing.assert_array_equal(lo, [-0.5, -0.5, -1, -1, -1, -1])
    np.testing.assert_array_equal(hi, [0.5, 0.5, 1, 1, 1, 1])


@pytest.mark.parametrize(
    ("a", "psi"), [(-1.0, 0.0), (-0.5, 0.5 * np.pi), (0.0, np.pi), (0.5, 1.5 * np.pi)]
)
def test_angle_action_is_psi_pi_a_plus_one(a, psi):
    d = task.action_to_direction(np.array([[a]]), "angle")
    np.testing.assert_allclose(d[0], [np.cos(psi), np.sin(psi)], atol=1e-15)


def test_angle_action_is_clipped_and_direction_is_normalised_with_zero_guard():
    d = task.action_to_direction(np.array([[3.0], [-7.0]]), "angle")
    np.testing.assert_allclose(d, [[1.0, 0.0], [1.0, 0.0]], atol=1e-12)
    a = np.array([[3.0, 4.0], [0.0, 0.0], [1e-300, 0.0], [1e-9, 0.0]])
    d = task.action_to_direction(a, "direction")
    # No longer than UNIT_EPS: no direction, no self-driven force (as in the learners).
    np.testing.assert_allclose(d, [[0.6, 0.8], [0.0, 0.0], [0.0, 0.0], [1.0, 0.0]])
    with pytest.raises(ValueError, match="shape"):
        task.action_to_direction(np.zeros((3, 2)), "angle")
    with pytest.raises(ValueError, match="NaN"):
        task.action_to_direction(np.array([[np.nan]]), "angle")


def test_direction_to_action_inverts_the_mapping():
    rng = np.random.default_rng(0)
    d = task.action_to_direction(rng.normal(size=(100, 2)), "direction")
    for mode in ("angle", "direction"):
        a = task.direction_to_action(d, mode)
        assert a.shape == (100, task.action_dim(mode))
        if mode == "angle":
            assert a.min() >= -1.0 and a.max() < 1.0
        np.testing.assert_allclose(task.action_to_direction(a, mode), d, atol=1e-12)


def test_local_reward_matches_the_paper_formula():
    c = np.array([[0.6, 0.8]] * 4)
    perp = np.array([-0.8, 0.6])
    d = np.stack([c[0], perp, -c[0], (c[0] + perp) / np.sqrt(2)])
    r = task.local_reward(d, c)
    expected = [0.0, np.exp(-((np.pi / 2) ** 2)) - 1, np.exp(-(np.pi**2)) - 1]
    np.testing.assert_allclose(r[:3], expected, atol=1e-15)
    np.testing.assert_allclose(r[3], np.exp(-((np.pi / 4) ** 2)) - 1, rtol=1e-12)
    assert r[0] == 0.0  # exactly, not just close


def test_local_reward_edge_cases():
    # No C3a cue: nothing to imitate, no penalty.
    assert task.local_reward(np.array([[1.0, 0.0]]), np.zeros((1, 2)))[0] == 0.0
    # No drive against a cue: scored as a perpendicular move.
    r = task.local_reward(np.zeros((1, 2)), np.array([[0.0, 1.0]]))
    assert r[0] == pytest.approx(np.exp(-((np.pi / 2) ** 2)) - 1)


def test_step_reward_and_mixture_for_leaders_and_followers():
    cfg = load_config("leaders_followers")
    arrived = np.array([[False, True]])
    np.testing.assert_array_equal(task.step_reward(arrived, cfg), [[-0.1, 0.0]])
    r_local = np.array([[-0.5, -0.5, -0.5]])
    r_step = np.array([[-0.1, 0.0, -0.1]])
    w = np.array([0.3, 0.3, 1.0])
    np.testing.assert_allclose(
        task.mixed_reward(r_local, r_step, w), [[0.3 * -0.5 + 0.7 * -0.1, 0.3 * -0.5, -0.5]]
    )
    # A leader without CoA (w = 0) is paid the step reward only, whatever its direction.
    np.testing.assert_array_equal(
        task.rewards(
            np.array([[[1.0, 0.0]]]),
            np.array([[[0.0, 1.0]]]),
            np.array([[False]]),
            np.array([0.0]),
            cfg,
        ),
        [[-0.1]],
    )
