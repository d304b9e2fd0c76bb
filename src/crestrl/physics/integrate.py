"""Leapfrog (velocity Verlet) integration of eq. 4 with the damping of eq. 3 (paper eqs. 5-7).

The paper writes the half-kick / drift / half-kick form but its damping force depends on the
velocity it is updating. We evaluate the first half kick with v(t) and treat the damping of the
second half kick implicitly (trapezoidal), which gives, for acceleration a = f - v / tau with f
the velocity-independent part,

    v_half   = v(t) + (f(t) - v(t) / tau) dt / 2                      (eq. 5)
    r(t+dt)  = r(t) + v_half dt                                        (eq. 6)
    v(t+dt)  = (v_half + f(t+dt) dt / 2) / (1 + dt / (2 tau))          (eq. 7, solved for v)

This keeps the scheme second order and explicit in positions, and has the exact terminal
speed |f| tau (a free cell under the constant force A0 reaches A0 tau / m; docs/model/physics.md 2.7
documents the choice). The damping alone is stable for any dt / tau (the velocity factor
(1 - dt / 2 tau) / (1 + dt / 2 tau) has modulus below one), but the contact forces in f are
explicit, and the stiff exponential repulsion of eq. 2 needs a step short against a collision:
with the default contact parameters, collisions throw cells out of the box from dt = 0.2
(leaders_followers) or 0.27 (leaders_cil) on. The config therefore allows physics.dt <= 0.15,
and a simulation whose state blows up stops with an error. The authors' code used one force
evaluation per step (semi-implicit Euler) instead.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]


def half_kick_drift(
    positions: Array, velocities: Array, accel_free: Array, dt: float, tau: float
) -> tuple[Array, Array]:
    """Eqs. 5-6: return (r(t+dt), v_half) given f(t), the velocity-independent acceleration."""
    v_half = velocities + (accel_free - velocities / tau) * (0.5 * dt)
    return positions + v_half * dt, v_half


def final_kick(v_half: Array, accel_free_new: Array, dt: float, tau: float) -> Array:
    """Eq. 7 with implicit damping: v(t+dt) from v_half and f(t+dt)."""
    return (v_half + accel_free_new * (0.5 * dt)) / (1.0 + 0.5 * dt / tau)
