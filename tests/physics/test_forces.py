"""Physical invariants of the contact laws and the integrator (paper eqs. 1-7)."""

import numpy as np
import pytest

from crestrl.physics import (
    contact_acceleration,
    contact_acceleration_reference,
    final_kick,
    half_kick_drift,
    pair_repulsion_dense,
)

B, E, MC, SIZE = 100.0, 0.08, 80.0, 10.0


def _random_cells(rng, n, size=SIZE, d=0.5):
    pos = rng.uniform(0.1, size - 0.1, size=(n, 2))
    return pos, np.full(n, d)


def test_free_cell_terminal_speed_is_a0_tau_over_m():
    a0, tau, m, dt = 0.4, 0.5, 1.0, 0.1
    pos, vel = np.zeros((1, 2)), np.zeros((1, 2))
    f = np.array([[a0 / m, 0.0]])
    for _ in range(300):  # 60 relaxation times
        pos, vh = half_kick_drift(pos, vel, f, dt, tau)
        vel = final_kick(vh, f, dt, tau)
    speed = float(np.hypot(*vel[0]))
    assert speed == pytest.approx(a0 * tau / m, rel=0.01)
    assert speed == pytest.approx(0.2, rel=1e-6)  # the implicit half kick has the exact limit


def test_pair_forces_equal_and_opposite():
    rng = np.random.default_rng(1)
    pos, d = _random_cells(rng, 60, size=3.0)  # crowded: many overlaps
    pos += 3.5  # keep away from the walls
    active = np.ones(60, dtype=bool)
    f = pair_repulsion_dense(pos, d, B, E, active)
    assert np.abs(f).max() > 1.0  # there are contacts
    np.testing.assert_allclose(f.sum(axis=0), 0.0, atol=1e-9 * np.abs(f).max())
    two = pair_repulsion_dense(
        np.array([[5.0, 5.0], [5.3, 5.1]]), np.full(2, 0.5), B, E, np.ones(2, dtype=bool)
    )
    np.testing.assert_allclose(two[0], -two[1], rtol=0, atol=1e-14)
    r = np.hypot(0.3, 0.1)
    assert np.hypot(*two[0]) == pytest.approx(B * np.exp((0.5 - r) / E), rel=1e-12)


@pytest.mark.parametrize("n", [1, 2, 17, 300])
def test_cell_list_equals_dense(n):
    rng = np.random.default_rng(n)
    pos, d = _random_cells(rng, n, size=SIZE)
    d[::3] = 0.7  # mixed diameters (placodes may differ)
    active = rng.random(n) > 0.1
    ref = contact_acceleration_reference(pos, d, active, SIZE, B, E, MC)
    out = np.empty_like(pos)
    contact_acceleration(pos, d, active, SIZE, B, E, MC, out)
    scale = max(1.0, np.abs(ref).max())
    np.testing.assert_allclose(out, ref, rtol=0, atol=1e-12 * scale)
    assert np.all(out[~active] == 0.0)


def test_wall_pushes_inward():
    pos = np.array([[0.2, 5.0], [9.9, 5.0], [5.0, 0.1], [5.0, 9.8]])
    acc = contact_acceleration_reference(
        pos, np.full(4, 0.5), np.ones(4, dtype=bool), SIZE, B, E, MC
    )
    assert acc[0, 0] > 0 and acc[1, 0] < 0 and acc[2, 1] > 0 and acc[3, 1] < 0
    np.testing.assert_allclose(acc[[0, 1], 1], 0.0)
    assert acc[0, 0] == pytest.approx(B / MC * np.exp((0.25 - 0.2) / E), rel=1e-12)
