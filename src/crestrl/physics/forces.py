"""Forces of the particle model (paper section 2.1), readable NumPy reference.

Every function is a pure function of arrays. Shapes: N particles, positions (N, 2),
velocities (N, 2), diameters (N,). Contact laws return *accelerations*: the force of eq. 2
divided by the contact inertia (``contact_mass``; docs/model/physics.md 2.2 explains why it
is not m).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]


def self_driven(directions: Array, magnitude: Array | float) -> Array:
    """Eq. 1: F = A (cos psi, sin psi), given unit ``directions`` (N, 2) and A (N,) or scalar."""
    return np.asarray(magnitude, dtype=np.float64).reshape(-1, 1) * directions


def damping(velocities: Array, mass: float, tau: float) -> Array:
    """Eq. 3: F = -(m / tau) v."""
    return -(mass / tau) * velocities


def repulsion_magnitude(overlap: Array, strength: float, length: float) -> Array:
    """Eq. 2 magnitude B exp((d_ij - r_ij) / E) for ``overlap = d_ij - r_ij > 0``, else 0."""
    return np.where(
        overlap > 0.0, strength * np.exp(np.minimum(overlap, 50 * length) / length), 0.0
    )


def pair_repulsion_dense(
    positions: Array, diameters: Array, strength: float, length: float, active: NDArray[np.bool_]
) -> Array:
    """Eq. 2 summed over all pairs of ``active`` particles (O(N^2), the reference).

    Returns the force on each particle (N, 2); inactive particles get 0 and exert nothing.
    """
    n = positions.shape[0]
    out = np.zeros((n, 2))
    idx = np.flatnonzero(active)
    if idx.size < 2:
        return out
    p = positions[idx]
    diff = p[:, None, :] - p[None, :, :]  # r_i - r_j
    dist = np.sqrt((diff**2).sum(-1))
    d_eq = (diameters[idx][:, None] + diameters[idx][None, :]) / 2
    np.fill_diagonal(dist, np.inf)
    mag = repulsion_magnitude(d_eq - dist, strength, length)
    with np.errstate(invalid="ignore", divide="ignore"):
        unit = np.where(dist[..., None] > 0, diff / dist[..., None], 0.0)
    out[idx] = (mag[..., None] * unit).sum(axis=1)
    return out


def wall_repulsion(
    positions: Array, diameters: Array, size: float, strength: float, length: float
) -> Array:
    """Eq. 2 against the four walls of [0, size]^2, along each wall's inward normal.

    The equilibrium distance to a wall is the cell radius (a wall has no thickness).
    """
    r = diameters / 2
    x, y = positions[:, 0], positions[:, 1]
    fx = repulsion_magnitude(r - x, strength, length) - repulsion_magnitude(
        r - (size - x), strength, length
    )
    fy = repulsion_magnitude(r - y, strength, length) - repulsion_magnitude(
        r - (size - y), strength, length
    )
    return np.stack([fx, fy], axis=1)


def contact_acceleration_reference(
    positions: Array,
    diameters: Array,
    active: NDArray[np.bool_],
    size: float,
    strength: float,
    length: float,
    contact_mass: float,
) -> Array:
    """Cell-cell plus cell-wall contact acceleration of every particle (N, 2), dense pairs."""
    f = pair_repulsion_dense(positions, diameters, strength, length, active)
    f += np.where(
        active[:, None], wall_repulsion(positions, diameters, size, strength, length), 0.0
    )
    return f / contact_mass
