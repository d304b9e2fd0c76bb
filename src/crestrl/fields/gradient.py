"""Gradients of node fields at arbitrary points (readable NumPy references).

Cells steer along the chemical gradient of fields ``C[iy, ix]`` (shape ``(n, n)``) that eq. 9
of Zhang et al. evolves on the node grid. The gradient at a point is the bilinear
interpolation of *nodal* gradients:

* interior nodes: central differences ``(C_{i+1} - C_{i-1}) / (2 dx)``;
* zero-flux walls: the normal component is 0, which is what the mirror ghost ``C_{-1} = C_1``
  of the diffusion scheme gives in the central difference; the tangential one stays central;
* absorbing walls: one-sided differences ``(C_1 - C_0) / dx``.

Points are clipped into the box ``[0, (n - 1) dx]^2``. Results are ``(M, 2)`` arrays of
``(d/dx, d/dy)`` in float64. The compiled twins live in :mod:`crestrl.fields.kernels`.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from crestrl.actions import UNIT_EPS, unit  # the zero-vector rule, re-exported
from crestrl.errors import ConfigError
from crestrl.fields.diffusion import check_boundary

__all__ = [
    "UNIT_EPS",
    "gradient_at_each_reference",
    "gradient_at_reference",
    "interpolate",
    "nodal_gradient",
    "ring_gradient",
    "unit",
]

F64 = npt.NDArray[np.float64]


def _field(C: npt.ArrayLike) -> F64:
    field = np.asarray(C, dtype=np.float64)
    if field.ndim != 2 or min(field.shape) < 2:
        raise ConfigError(f"field must be a 2-D array of at least 2 x 2 nodes, got {field.shape}")
    return field


def _points(points: npt.ArrayLike) -> F64:
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    if np.isnan(pts).any():
        raise ValueError("points contain NaN")
    return pts


def nodal_gradient(C: npt.ArrayLike, spacing: float = 0.1, boundary: str = "zero_flux") -> F64:
    """Gradient at every node, shape ``(2, n, n)``: ``[dC/dx, dC/dy]``, each ``[iy, ix]``."""
    check_boundary(boundary)
    field = _field(C)
    h = float(spacing)
    gx = np.empty_like(field)
    gy = np.empty_like(field)
    gx[:, 1:-1] = (field[:, 2:] - field[:, :-2]) / (2.0 * h)
    gy[1:-1, :] = (field[2:, :] - field[:-2, :]) / (2.0 * h)
    if boundary == "zero_flux":
        # Central difference with the mirror ghost C_{-1} = C_{1}: exactly zero.
        gx[:, 0] = gx[:, -1] = 0.0
        gy[0, :] = gy[-1, :] = 0.0
    else:
        gx[:, 0] = (field[:, 1] - field[:, 0]) / h
        gx[:, -1] = (field[:, -1] - field[:, -2]) / h
        gy[0, :] = (field[1, :] - field[0, :]) / h
        gy[-1, :] = (field[-1, :] - field[-2, :]) / h
    return np.stack([gx, gy])


def _cells(
    pts: F64, spacing: float, shape: tuple[int, ...]
) -> tuple[npt.NDArray[np.int64], npt.NDArray[np.int64], F64, F64]:
    """Lower-left node ``(iy0, ix0)`` and fractions ``(fy, fx)`` of clipped points."""
    ny, nx = shape
    h = float(spacing)
    x = np.clip(pts[:, 0], 0.0, (nx - 1) * h) / h
    y = np.clip(pts[:, 1], 0.0, (ny - 1) * h) / h
    # A point on the upper wall belongs to the last cell, at fraction 1.
    ix0 = np.minimum(np.floor(x).astype(np.int64), nx - 2)
    iy0 = np.minimum(np.floor(y).astype(np.int64), ny - 2)
    return iy0, ix0, y - iy0, x - ix0


def _bilinear(
    g: F64, iy0: npt.NDArray[np.int64], ix0: npt.NDArray[np.int64], fy: F64, fx: F64
) -> F64:
    # Same operation order as the numba kernels, so they agree to the last bit.
    return (
        (1.0 - fx) * (1.0 - fy) * g[iy0, ix0]
        + fx * (1.0 - fy) * g[iy0, ix0 + 1]
        + (1.0 - fx) * fy * g[iy0 + 1, ix0]
        + fx * fy * g[iy0 + 1, ix0 + 1]
    )


def interpolate(C: npt.ArrayLike, points: npt.ArrayLike, spacing: float = 0.1) -> F64:
    """Bilinear interpolation of a node field at points.

    Args:
        C: field ``C[iy, ix]``, shape ``(n, n)``.
        points: ``(M, 2)`` points ``(x, y)``; clipped into the box.
        spacing: node distance.

    Returns:
        ``(M,)`` float64 values.
    """
    field = _field(C)
    pts = _points(points)
    return _bilinear(field, *_cells(pts, spacing, field.shape))


def gradient_at_reference(
    C: npt.ArrayLike,
    points: npt.ArrayLike,
    spacing: float = 0.1,
    boundary: str = "zero_flux",
) -> F64:
    """Gradient of a node field at arbitrary points (bilinear in the nodal gradients).

    Args:
        C: field ``C[iy, ix]``, shape ``(n, n)``.
        points: ``(M, 2)`` points ``(x, y)``; clipped into the box.
        spacing: node distance dx = dy.
        boundary: ``"zero_flux"`` or ``"absorbing"`` (how wall nodes differentiate).

    Returns:
        ``(M, 2)`` float64 array of ``(dC/dx, dC/dy)``.
    """
    grad = nodal_gradient(C, spacing, boundary)
    pts = _points(points)
    cells = _cells(pts, spacing, grad.shape[1:])
    return np.stack([_bilinear(grad[0], *cells), _bilinear(grad[1], *cells)], axis=1)


def gradient_at_each_reference(
    fields: npt.ArrayLike,
    points: npt.ArrayLike,
    spacing: float = 0.1,
    boundary: str = "zero_flux",
) -> F64:
    """Gradient of each field ``fields[i]`` at its own point ``points[i]``: each cell in its
    own C3a field, for example.

    Args:
        fields: ``(F, n, n)`` fields.
        points: ``(F, 2)`` points, one per field.
        spacing, boundary: as in :func:`gradient_at_reference`.

    Returns:
        ``(F, 2)`` float64 array.
    """
    stack = np.asarray(fields)
    pts = _points(points)
    if stack.ndim != 3 or pts.shape[0] != stack.shape[0]:
        raise ConfigError(
            "gradient_at_each_reference: need (F, n, n) fields and (F, 2) points, got "
            f"{stack.shape} and {pts.shape}"
        )
    out = np.empty((stack.shape[0], 2), dtype=np.float64)
    for f in range(stack.shape[0]):
        out[f] = gradient_at_reference(stack[f], pts[f : f + 1], spacing, boundary)[0]
    return out


def ring_gradient(
    C: npt.ArrayLike,
    points: npt.ArrayLike,
    radius: float,
    n_samples: int = 16,
    spacing: float = 0.1,
    boundary: str = "zero_flux",
) -> F64:
    """Membrane-ring estimate of the gradient: ``2 / (N R) * sum_k C(p + R u_k) u_k``.

    ``u_k = (cos 2 pi k / N, sin 2 pi k / N)``; ``C`` is sampled bilinearly. For a linear
    field the estimate is exact (``sum_k (a . u_k) u_k = N a / 2`` for ``N >= 3``). Ring samples
    outside the box are mirrored back for zero-flux walls (the even extension the mirror ghost
    nodes describe) and clipped onto the wall for absorbing ones (whose wall value is 0).

    Args:
        C: field ``C[iy, ix]``, shape ``(n, n)``.
        points: ``(M, 2)`` ring centres.
        radius: ring radius R > 0 (e.g. the cell radius).
        n_samples: number N >= 3 of equally spaced samples.
        spacing, boundary: as in :func:`gradient_at_reference`.

    Returns:
        ``(M, 2)`` float64 array.
    """
    check_boundary(boundary)
    if not radius > 0 or n_samples < 3:
        raise ConfigError(
            f"ring_gradient: need radius > 0 and n_samples >= 3 (radius={radius}, "
            f"n_samples={n_samples})"
        )
    field = _field(C)
    pts = _points(points)
    theta = 2.0 * np.pi * np.arange(n_samples) / n_samples
    u = np.stack([np.cos(theta), np.sin(theta)], axis=1)  # (N, 2)
    ring = pts[:, None, :] + radius * u[None, :, :]  # (M, N, 2)
    if boundary == "zero_flux":
        extent = (np.array(field.shape[::-1], dtype=np.float64) - 1.0) * spacing
        ring = np.abs(ring)
        ring = extent - np.abs(extent - ring)
    values = interpolate(field, ring.reshape(-1, 2), spacing).reshape(len(pts), n_samples)
    return (2.0 / (n_samples * radius)) * (values @ u)
