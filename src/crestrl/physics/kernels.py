"""Compiled (numba) contact forces with a cell list; equal to the dense reference to 1e-12.

The box is cut into square bins no smaller than the largest active diameter, so every
touching pair lies in the same or a neighbouring bin: cost O(N) instead of O(N^2).
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange
from numpy.typing import NDArray


@njit(cache=True)
def _magnitude(overlap: float, strength: float, length: float) -> float:
    if overlap <= 0.0:
        return 0.0
    # Same clip as the reference: a deep overlap must not overflow exp.
    return strength * np.exp(min(overlap, 50.0 * length) / length)


@njit(cache=True)
def contact_acceleration(
    positions: NDArray[np.float64],
    diameters: NDArray[np.float64],
    active: NDArray[np.bool_],
    size: float,
    strength: float,
    length: float,
    contact_mass: float,
    out: NDArray[np.float64],
) -> None:
    """Write cell-cell plus wall contact acceleration of every particle into ``out`` (N, 2)."""
    n = positions.shape[0]
    out[:, :] = 0.0
    cutoff = 0.0
    for i in range(n):
        if active[i] and diameters[i] > cutoff:
            cutoff = diameters[i]
    if cutoff <= 0.0:
        return
    nbin = max(1, int(size / cutoff))
    width = size / nbin
    head = np.full(nbin * nbin, -1, dtype=np.int64)
    nxt = np.full(n, -1, dtype=np.int64)
    bx = np.zeros(n, dtype=np.int64)
    by = np.zeros(n, dtype=np.int64)
    for i in range(n):
        if not active[i]:
            continue
        cx = min(max(int(positions[i, 0] / width), 0), nbin - 1)
        cy = min(max(int(positions[i, 1] / width), 0), nbin - 1)
        bx[i] = cx
        by[i] = cy
        c = cy * nbin + cx
        nxt[i] = head[c]
        head[c] = i
    for i in range(n):
        if not active[i]:
            continue
        xi = positions[i, 0]
        yi = positions[i, 1]
        for oy in range(-1, 2):
            cy = by[i] + oy
            if cy < 0 or cy >= nbin:
                continue
            for ox in range(-1, 2):
                cx = bx[i] + ox
                if cx < 0 or cx >= nbin:
                    continue
                j = head[cy * nbin + cx]
                while j != -1:
                    if j > i:
                        dx = xi - positions[j, 0]
                        dy = yi - positions[j, 1]
                        r = np.sqrt(dx * dx + dy * dy)
                        d_eq = 0.5 * (diameters[i] + diameters[j])
                        if 0.0 < r < d_eq:
                            f = _magnitude(d_eq - r, strength, length) / r
                            out[i, 0] += f * dx
                            out[i, 1] += f * dy
                            out[j, 0] -= f * dx
                            out[j, 1] -= f * dy
                    j = nxt[j]
    for i in range(n):
        if not active[i]:
            continue
        rad = 0.5 * diameters[i]
        x = positions[i, 0]
        y = positions[i, 1]
        out[i, 0] += _magnitude(rad - x, strength, length)
        out[i, 0] -= _magnitude(rad - (size - x), strength, length)
        out[i, 1] += _magnitude(rad - y, strength, length)
        out[i, 1] -= _magnitude(rad - (size - y), strength, length)
    inv = 1.0 / contact_mass
    for i in range(n):
        out[i, 0] *= inv
        out[i, 1] *= inv


@njit(cache=True, parallel=True)
def leapfrog_batch(
    positions: NDArray[np.float64],
    velocities: NDArray[np.float64],
    accel_contact: NDArray[np.float64],
    drive: NDArray[np.float64],
    mobile: NDArray[np.bool_],
    active: NDArray[np.bool_],
    diameters: NDArray[np.float64],
    size: float,
    strength: float,
    length: float,
    contact_mass: float,
    dt: float,
    tau: float,
) -> None:
    """One leapfrog step of B independent worlds in place, in parallel over worlds.

    Fuses :func:`crestrl.physics.integrate.half_kick_drift`, the cell-list contact search and
    :func:`crestrl.physics.integrate.final_kick` with the same arithmetic in the same order.
    Shapes: positions, velocities, accel_contact, drive (B, M, 2); mobile, active (B, M);
    diameters (M,). ``accel_contact`` holds the contact acceleration at the current positions
    on entry and at the new ones on exit; immobile particles keep their place and get v = 0.
    """
    nb = positions.shape[0]
    m = positions.shape[1]
    h = 0.5 * dt
    denom = 1.0 + 0.5 * dt / tau
    for b in prange(nb):
        for i in range(m):
            if mobile[b, i]:
                for k in range(2):
                    v = velocities[b, i, k]
                    vh = v + ((drive[b, i, k] + accel_contact[b, i, k]) - v / tau) * h
                    positions[b, i, k] = positions[b, i, k] + vh * dt
                    velocities[b, i, k] = vh
        contact_acceleration(
            positions[b],
            diameters,
            active[b],
            size,
            strength,
            length,
            contact_mass,
            accel_contact[b],
        )
        for i in range(m):
            for k in range(2):
                if mobile[b, i]:
                    a = drive[b, i, k] + accel_contact[b, i, k]
                    velocities[b, i, k] = (velocities[b, i, k] + a * h) / denom
                else:
                    velocities[b, i, k] = 0.0
