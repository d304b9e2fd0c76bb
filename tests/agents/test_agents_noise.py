"""Exploration noise: OU statistics, reset, scale, generator discipline; the schedule."""

import math

import numpy as np
import pytest

from crestrl.agents.noise import GaussianAngleNoise, LinearSchedule, OUNoise


def _stationary_std(theta, sigma, dt, seed=0):
    ou = OUNoise((2000,), theta, sigma, dt, np.random.default_rng(seed))
    for _ in range(int(10 / (theta * dt))):  # 10 relaxation times of burn-in
        ou.sample()
    draws = np.stack([ou.sample() for _ in range(200)])
    return float(draws.std())


@pytest.mark.parametrize(("theta", "sigma", "dt"), [(0.15, 0.2, 1.0), (0.15, 0.2, 0.1)])
def test_ou_stationary_std(theta, sigma, dt):
    std = _stationary_std(theta, sigma, dt)
    # Continuous OU dx = -theta x dt + sigma dW: std sigma / sqrt(2 theta), whatever the step
    # (it equals sigma sqrt(dt / (2 theta)) only for dt = 1, the paper's per-decision use).
    continuous = sigma / math.sqrt(2 * theta)
    # The Euler recursion x' = (1 - theta dt) x + sigma sqrt(dt) n, solved exactly.
    exact_discrete = sigma / math.sqrt(theta * (2 - theta * dt))
    assert std == pytest.approx(continuous, rel=0.10)
    assert std == pytest.approx(exact_discrete, rel=0.03)
    if dt == 1.0:
        assert std == pytest.approx(sigma * math.sqrt(dt / (2 * theta)), rel=0.10)


def test_ou_reset_all_and_some_slots():
    ou = OUNoise((4, 1), 0.15, 0.2, 1.0, np.random.default_rng(0))
    for _ in range(10):
        ou.sample()
    assert np.all(ou.x != 0)
    ou.reset([1, 3])
    assert np.count_nonzero(ou.x[[1, 3]]) == 0 and np.all(ou.x[[0, 2]] != 0)
    ou.reset()
    assert np.count_nonzero(ou.x) == 0


def test_ou_first_step_from_rest_is_sigma_sqrt_dt_times_normal_and_scale_multiplies():
    a = OUNoise((5,), 0.15, 0.2, 0.25, np.random.default_rng(7))
    b = OUNoise((5,), 0.15, 0.2, 0.25, np.random.default_rng(7))
    b.scale = 0.5
    normals = np.random.default_rng(7).standard_normal(5)
    np.testing.assert_allclose(a.sample(), 0.2 * 0.5 * normals)
    np.testing.assert_allclose(b.sample(), 0.5 * 0.2 * 0.5 * normals)


def test_noise_uses_only_its_own_generator():
    # Reading the legacy global state is the point here (nothing may advance it).
    before = np.random.get_state()[1].copy()  # noqa: NPY002
    ou = OUNoise((3,), 0.15, 0.2, 1.0, np.random.default_rng(1))
    ga = GaussianAngleNoise(0.3, np.random.default_rng(1), (3,))
    ou.sample()
    ga.sample()
    assert np.array_equal(np.random.get_state()[1], before)  # noqa: NPY002


def test_noise_state_round_trip():
    ou = OUNoise((3,), 0.15, 0.2, 1.0, np.random.default_rng(1))
    ou.sample()
    state = ou.state_dict()
    expected = [ou.sample() for _ in range(3)]
    other = OUNoise((3,), 0.15, 0.2, 1.0, np.random.default_rng(99))
    other.load_state_dict(state)
    np.testing.assert_array_equal(np.stack([other.sample() for _ in range(3)]), expected)


def test_gaussian_angle_std():
    ga = GaussianAngleNoise(0.3, np.random.default_rng(0), (100000,))
    assert ga.sample().std() == pytest.approx(0.3, rel=0.02)


def test_linear_schedule():
    s = LinearSchedule(0.2, 0.01, 100)
    assert s(0) == 0.2
    assert s(50) == pytest.approx(0.105)
    assert s(100) == pytest.approx(0.01)
    assert s(10**6) == pytest.approx(0.01)
    assert LinearSchedule(0.2, 0.01, 0)(500) == 0.2
