"""Readable NumPy reference of the explicit diffusion scheme (Zhang et al., eq. 9).

Eq. 9 is the forward-time centred-space (FTCS) update

    C_{i,j}^{t+1} = C_{i,j}^t + dt D ((C_{i+1,j} - 2 C_{i,j} + C_{i-1,j}) / dx^2
                                     + (C_{i,j+1} - 2 C_{i,j} + C_{i,j-1}) / dy^2),

here with dx = dy, so one substep needs only ``r = D dt / dx^2``. An optional linear decay
``-k C`` enters as ``- decay_dt * C`` with ``decay_dt = k dt``. Fields are ``C[iy, ix]`` arrays
of shape ``(n, n)`` (see :mod:`crestrl.fields.grid`).

Boundaries:
    ``"zero_flux"``: mirrored ghost nodes, ``C_{-1} = C_{1}`` and ``C_{n} = C_{n-2}``, so the
    centred flux through each wall vanishes and the trapezoid total is conserved exactly.
    ``"absorbing"``: the wall nodes are set to 0 after every update (a perfect sink).

Sources are disks whose covered nodes are *held* at a value ``C0``: they are reset before the
first substep and after every substep, and a held node wins over an absorbing wall. Sources may
hold different values (:func:`held_values`): a node two disks cover keeps the larger one.

The compiled kernels in :mod:`crestrl.fields.kernels` reproduce these functions to rounding.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import numpy.typing as npt

from crestrl.errors import ConfigError

__all__ = [
    "BOUNDARIES",
    "check_boundary",
    "check_stability",
    "diffuse_reference",
    "ftcs_step_reference",
    "held_values",
    "stability_number",
]

#: Wall conditions of the fields: zero flux (the paper) or C = 0 on the walls.
BOUNDARIES = ("zero_flux", "absorbing")

# Slack for settings that sit exactly on the limit, e.g. dt = dx^2 / (4 D), whose stability
# number is 1 only up to rounding.
_LIMIT_SLACK = 1e-12


def check_boundary(boundary: str) -> str:
    """Return ``boundary`` if it is one of :data:`BOUNDARIES`, else raise ConfigError."""
    if boundary not in BOUNDARIES:
        raise ConfigError(f"unknown boundary {boundary!r}; expected one of {', '.join(BOUNDARIES)}")
    return boundary


def stability_number(D: float, dt: float, dx: float, decay: float = 0.0) -> float:
    """``4 D dt / dx^2 + decay dt``; the 2D FTCS scheme of eq. 9 is stable iff it is <= 1.

    This is the condition that keeps the weight ``1 - 4 r - decay dt`` of the old centre value
    non-negative, so every update is a convex combination (no overshoot, no negative
    concentrations); for ``decay = 0`` it is the familiar ``D dt / dx^2 <= 1/4``.
    """
    return 4.0 * D * dt / dx**2 + decay * dt


def check_stability(
    D: float, dt: float, dx: float, decay: float = 0.0, name: str = "field"
) -> float:
    """Refuse settings for which eq. 9 is unstable; return ``r = D dt / dx^2`` otherwise.

    Args:
        D: diffusion coefficient, > 0.
        dt: substep length, > 0.
        dx: node spacing, > 0.
        decay: linear decay rate k >= 0 (the field loses ``k C dt`` per substep).
        name: the field's name, used to start the error message (e.g. ``"c3a"``).

    Raises:
        ConfigError: with a one-line message naming the offending number and the largest
            stable dt.
    """
    for label, value in (("D", D), ("dt", dt), ("dx", dx)):
        if not (math.isfinite(value) and value > 0):
            raise ConfigError(f"{name}: {label} must be positive and finite ({label}={value})")
    if not (math.isfinite(decay) and decay >= 0):
        raise ConfigError(f"{name}: decay must be >= 0 and finite (decay={decay})")
    number = stability_number(D, dt, dx, decay)
    if number > 1.0 + _LIMIT_SLACK:
        dt_max = 1.0 / (4.0 * D / dx**2 + decay)
        if decay == 0.0:
            raise ConfigError(
                f"{name}: D*dt/dx^2 = {D * dt / dx**2:.6g} exceeds the 2D FTCS limit 0.25 "
                f"(D={D:g}, dt={dt:g}, dx={dx:g}); reduce dt to at most {dt_max:.6g}"
            )
        raise ConfigError(
            f"{name}: 4*D*dt/dx^2 + decay*dt = {number:.6g} exceeds the 2D FTCS limit 1 "
            f"(D={D:g}, dt={dt:g}, dx={dx:g}, decay={decay:g}); reduce dt to at most "
            f"{dt_max:.6g}"
        )
    return D * dt / dx**2


def ftcs_step_reference(
    C: npt.NDArray[Any], r: float, decay_dt: float, boundary: str
) -> npt.NDArray[Any]:
    """One FTCS substep of eq. 9 on a field of shape ``(n, n)``; returns a new array.

    Args:
        C: field ``C[iy, ix]``, shape ``(n, n)`` with ``n >= 2``, float32 or float64.
        r: ``D dt / dx^2``.
        decay_dt: ``k dt`` of the linear decay (0 for none).
        boundary: ``"zero_flux"`` or ``"absorbing"``.
    """
    check_boundary(boundary)
    # Scalars in the field's dtype keep float32 fields in float32 arithmetic (as the compiled
    # kernels do) even when r arrives as a NumPy float64.
    r, decay_dt = C.dtype.type(r), C.dtype.type(decay_dt)
    # "reflect" repeats the neighbour, not the wall node: C_{-1} = C_{1}. For absorbing walls
    # the ghost values only reach the wall nodes themselves, which are zeroed below.
    P = np.pad(C, 1, mode="reflect")
    east, west = P[1:-1, 2:], P[1:-1, :-2]  # C_{i+1,j}, C_{i-1,j} (i along x)
    north, south = P[2:, 1:-1], P[:-2, 1:-1]  # C_{i,j+1}, C_{i,j-1}
    new = C + r * ((east - 2.0 * C + west) + (north - 2.0 * C + south)) - decay_dt * C
    if boundary == "absorbing":
        new[0, :] = 0.0
        new[-1, :] = 0.0
        new[:, 0] = 0.0
        new[:, -1] = 0.0
    return new


def held_values(
    table: npt.ArrayLike, values: npt.ArrayLike
) -> tuple[npt.NDArray[np.int64], npt.NDArray[np.float64]]:
    """Held nodes of several sources and the value each is held at: ``(nodes, node_values)``.

    ``table`` is ``(S, K)`` (rows of :meth:`crestrl.fields.Grid.source_table`, ``-1`` padded),
    ``values`` ``(S,)``; a source of value 0 or less holds nothing (it secretes nothing; it is
    no sink), and a node two sources cover keeps the larger value.
    """
    rows = np.asarray(table, dtype=np.int64)
    vals = np.broadcast_to(np.asarray(values, dtype=np.float64), rows.shape[:1])
    best: dict[int, float] = {}
    for row, v in zip(rows, vals, strict=True):
        if v <= 0:
            continue
        for node in row[row >= 0].tolist():
            best[node] = max(best.get(node, v), v)
    nodes = np.array(sorted(best), dtype=np.int64)
    return nodes, np.array([best[k] for k in nodes.tolist()], dtype=np.float64)


def diffuse_reference(
    C: npt.NDArray[Any],
    held: npt.ArrayLike,
    value: float | npt.ArrayLike,
    r: float,
    decay_dt: float,
    boundary: str,
    substeps: int,
) -> npt.NDArray[Any]:
    """``substeps`` FTCS substeps of eq. 9 with source nodes held at ``value``.

    Args:
        C: field ``C[iy, ix]`` of shape ``(n, n)``; not modified.
        held: ``(K,)`` flat indices ``iy * n + ix`` of held nodes; ``-1`` entries are padding
            and ignored; may be empty.
        value: concentration C0 imposed on the held nodes, or one value per entry of
            ``held`` (see :func:`held_values`).
        r: ``D dt / dx^2``.
        decay_dt: ``k dt`` of the linear decay.
        boundary: ``"zero_flux"`` or ``"absorbing"``.
        substeps: number of substeps, >= 0.

    Returns:
        New array of the same shape and dtype as ``C``.
    """
    check_boundary(boundary)
    nodes = np.asarray(held, dtype=np.int64).reshape(-1)
    vals = np.broadcast_to(np.asarray(value, dtype=np.float64), nodes.shape)[nodes >= 0]
    nodes = nodes[nodes >= 0]
    out = np.array(C, copy=True)
    if not np.issubdtype(out.dtype, np.floating):
        out = out.astype(np.float64)
    out.flat[nodes] = vals
    for _ in range(int(substeps)):
        out = ftcs_step_reference(out, r, decay_dt, boundary)
        out.flat[nodes] = vals
    return out
