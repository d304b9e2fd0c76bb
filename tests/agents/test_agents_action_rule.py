"""One action rule: the env's action_to_direction and the learners' twins give one direction.

crestrl.actions holds the readable rule (psi = pi (a + 1) for "angle", u / |u| for
"direction" with no force for a vector no longer than UNIT_EPS); the torch actor and the numba
backend carry float32 copies of it, tested equal here, the zero vector included.
"""

import numpy as np
import pytest

from crestrl.actions import UNIT_EPS, action_to_direction, angle_to_psi
from crestrl.agents.backends import numba_backend
from crestrl.agents.ddpg import DDPG
from crestrl.config import DDPGConfig
from crestrl.envs import SingleLeaderEnv

BACKENDS = ("torch", "numba")


def _agent(action, backend):
    cfg = DDPGConfig(
        hidden=(8, 8), action=action, backend=backend, memory_size=64, learning_starts=64
    )
    return DDPG(4, cfg, seed=0)


def _step_env(action, seed=4):
    env = SingleLeaderEnv(action="direction")
    env.reset(seed=seed)
    obs, *_ = env.step(np.asarray(action, dtype=np.float32))
    return obs


def test_a_zero_direction_is_no_force_in_the_env_and_in_both_learners():
    zero = np.zeros((1, 2), dtype=np.float32)
    env_dir = action_to_direction(zero.astype(np.float64), "direction")
    np.testing.assert_array_equal(env_dir, [[0.0, 0.0]])
    resting = _step_env(env_dir[0])
    assert not np.array_equal(resting, _step_env([1.0, 0.0]))  # a force would show
    for backend in BACKENDS:
        agent = _agent("direction", backend)
        learned = agent.backend.directions(zero)
        np.testing.assert_array_equal(learned, env_dir, err_msg=backend)
        # What the cell does with the learner's direction is what the env does with a zero action.
        np.testing.assert_array_equal(_step_env(learned[0]), resting, err_msg=backend)
        np.testing.assert_array_equal(agent.critic_input(zero), zero, err_msg=backend)


@pytest.mark.parametrize("backend", BACKENDS)
def test_learner_directions_equal_the_env_rule(backend):
    rng = np.random.default_rng(3)
    agent = _agent("direction", backend)
    u = rng.normal(size=(500, 2)).astype(np.float32)
    u[:5] *= np.float32(1e-6)  # short but not zero: still a direction
    u[5] = 0.0
    u[6] = [UNIT_EPS / 2, 0.0]  # below UNIT_EPS: no direction
    want = action_to_direction(u.astype(np.float64), "direction")
    np.testing.assert_allclose(agent.backend.directions(u), want, atol=1e-6)
    np.testing.assert_array_equal(agent.backend.directions(u)[5:7], 0.0)

    angle = _agent("angle", backend)
    a = np.linspace(-1.0, 1.0, 401, dtype=np.float32)[:, None]
    want = action_to_direction(a.astype(np.float64), "angle")
    np.testing.assert_allclose(angle.backend.directions(a), want, atol=1e-6)


def test_numba_unit_vectors_equal_the_reference():
    rng = np.random.default_rng(5)
    u = (rng.normal(size=(300, 2)) * rng.choice([1e-13, 1e-7, 1.0, 1e3], size=(300, 1))).astype(
        np.float32
    )
    want = action_to_direction(u.astype(np.float64), "direction")
    got = numba_backend.critic_input(u, angle=False)
    np.testing.assert_allclose(got, want, atol=1e-6)
    short = np.hypot(u[:, 0].astype(np.float64), u[:, 1]) <= UNIT_EPS
    assert short.any() and np.all(got[short] == 0.0)


def test_angle_to_psi_is_one_rule_for_every_array_kind():
    import torch

    a = np.array([-1.0, -0.5, 0.0, 0.5, 1.0])
    np.testing.assert_allclose(angle_to_psi(a), np.pi * np.array([0.0, 0.5, 1.0, 1.5, 2.0]))
    t = angle_to_psi(torch.tensor(a, dtype=torch.float32))
    assert t.dtype == torch.float32
    np.testing.assert_allclose(t.numpy(), angle_to_psi(a), rtol=1e-6)
    f = angle_to_psi(a.astype(np.float32))
    assert f.dtype == np.float32
    np.testing.assert_array_equal(f, t.numpy())
