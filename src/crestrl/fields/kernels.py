"""Compiled (numba) kernels for the diffusion scheme of eq. 9 and for gradient sampling.

Every kernel here has a readable NumPy reference it is tested against:
:func:`diffuse`, :func:`diffuse_others` and :func:`diffuse_batch` reproduce
:func:`crestrl.fields.diffusion.diffuse_reference` to 1e-12 in float64 (the arithmetic is the
same expression in the same order; ``fastmath`` stays off so LLVM may not reassociate it), and
:func:`gradient_at_nb` / :func:`gradient_at_each_nb` reproduce
:func:`crestrl.fields.gradient.gradient_at` / :func:`~crestrl.fields.gradient.gradient_at_each`.

Conventions: fields are C-contiguous ``C[iy, ix]`` arrays of shape ``(n, n)`` (float32 or
float64); held nodes are flat indices ``iy * n + ix`` where ``-1`` entries are padding; the
boundary is passed as ``absorbing: bool`` (``False`` = zero-flux mirror walls). Arithmetic is
done in the field's dtype, so float32 fields stay in float32 throughout.

The kernels trust their arguments (no shape checks beyond what is needed for memory safety);
use :func:`crestrl.fields.diffusion.check_stability` to obtain a valid ``r``.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import numpy.typing as npt
from numba import njit, prange

__all__ = [
    "diffuse",
    "diffuse_batch",
    "diffuse_others",
    "gradient_at_each_nb",
    "gradient_at_nb",
]

Array = npt.NDArray[Any]


@njit(cache=True, fastmath=False)
def _edge(c: Any, west: Any, east: Any, south: Any, north: Any, r: Any, k: Any, two: Any) -> Any:
    """Eq. 9 at one node, written exactly as the interior loop and the reference write it."""
    return (c + r * ((east - two * c + west) + (north - two * c + south))) - k * c


@njit(cache=True, fastmath=False)
def _step(
    src: Array, dst: Array, s1: Array, d1: Array, r: Any, k: Any, two: Any, absorbing: bool
) -> None:
    """One substep of eq. 9 from ``src`` into ``dst`` (both ``(ny, nx)``), walls included.

    ``s1`` and ``d1`` are flat views of ``src`` and ``dst``.
    """
    ny, nx = src.shape
    # Rows 1..ny-2 as one flat run: one long branch-free loop vectorises far better than ny
    # short ones (LLVM's alias checks and remainder loops are paid once, not per row). The
    # wall columns ix = 0 and ix = nx-1 get wrapped, meaningless neighbours here and are
    # recomputed below; every read stays inside the array.
    m = (ny - 2) * nx
    south = s1[0:m]
    mid = s1[nx - 1 : nx + m + 1]
    north = s1[2 * nx : 2 * nx + m]
    out = d1[nx : nx + m]
    if k == 0:
        # Without decay "- k * c" subtracts an exact zero; dropping it saves two of the ten
        # floating-point operations per node and changes no result.
        for j in range(m):
            c = mid[j + 1]
            out[j] = c + r * ((mid[j + 2] - two * c + mid[j]) + (north[j] - two * c + south[j]))
    else:
        for j in range(m):
            c = mid[j + 1]
            out[j] = (
                c + r * ((mid[j + 2] - two * c + mid[j]) + (north[j] - two * c + south[j]))
            ) - k * c
    e = nx - 1
    t = ny - 1
    if absorbing:
        zero = two - two
        for ix in range(nx):
            dst[0, ix] = zero
            dst[t, ix] = zero
        for iy in range(1, t):
            dst[iy, 0] = zero
            dst[iy, e] = zero
        return
    # Zero-flux walls: the ghost of node 0 is node 1, the ghost of node n-1 is node n-2.
    for iy in range(1, t):
        dst[iy, 0] = _edge(
            src[iy, 0], src[iy, 1], src[iy, 1], src[iy - 1, 0], src[iy + 1, 0], r, k, two
        )
        dst[iy, e] = _edge(
            src[iy, e], src[iy, e - 1], src[iy, e - 1], src[iy - 1, e], src[iy + 1, e], r, k, two
        )
    for iy, gy in ((0, 1), (t, t - 1)):
        # Rows 0 and ny-1 read their mirror row gy twice; corners are mirrored both ways.
        row = src[iy]
        ghost = src[gy]
        out = dst[iy]
        for ix in range(1, e):
            c = row[ix]
            out[ix] = (
                c + r * ((row[ix + 1] - two * c + row[ix - 1]) + (ghost[ix] - two * c + ghost[ix]))
            ) - k * c
        out[0] = _edge(row[0], row[1], row[1], ghost[0], ghost[0], r, k, two)
        out[e] = _edge(row[e], row[e - 1], row[e - 1], ghost[e], ghost[e], r, k, two)


@njit(cache=True, fastmath=False)
def _valid_held(held: Array, size: int) -> Array:
    """The entries ``0 <= h < size`` of ``held``; ``-1`` padding (or garbage) is dropped."""
    count = 0
    for j in range(held.shape[0]):
        if 0 <= held[j] < size:
            count += 1
    out = np.empty(count, dtype=np.int64)
    count = 0
    for j in range(held.shape[0]):
        if 0 <= held[j] < size:
            out[count] = held[j]
            count += 1
    return out


@njit(cache=True, fastmath=False)
def _hold(flat: Array, nodes: Array, value: Any) -> None:
    for j in range(nodes.shape[0]):
        flat[nodes[j]] = value


@njit(cache=True, fastmath=False)
def _diffuse_one(
    C: Array,
    held: Array,
    value: float,
    r: float,
    decay_dt: float,
    absorbing: bool,
    substeps: int,
    work: Array,
) -> None:
    ny, nx = C.shape
    if ny < 2 or nx < 2 or work.shape[0] != ny or work.shape[1] != nx:
        raise ValueError("diffuse: C must be at least 2 x 2 and work must have C's shape")
    # Scalars in the field's dtype: a float64 r would silently promote float32 arithmetic.
    coef = np.empty(4, dtype=C.dtype)
    coef[0] = r
    coef[1] = decay_dt
    coef[2] = 2.0
    coef[3] = value
    rr, kk, two, val = coef[0], coef[1], coef[2], coef[3]
    size = ny * nx
    nodes = _valid_held(held, size)
    # Flat views need C-contiguous arrays; reshape refuses anything else.
    c1 = C.reshape(size)
    w1 = work.reshape(size)
    _hold(c1, nodes, val)
    for it in range(substeps):
        # Double buffering: even substeps go C -> work, odd ones work -> C.
        if it % 2 == 0:
            _step(C, work, c1, w1, rr, kk, two, absorbing)
            _hold(w1, nodes, val)
        else:
            _step(work, C, w1, c1, rr, kk, two, absorbing)
            _hold(c1, nodes, val)
    if substeps % 2 == 1:
        # An odd number of substeps leaves the newest state in the scratch buffer.
        c1[:] = w1


@njit(cache=True, fastmath=False)
def _check_stack(fields: Array, work: Array) -> None:
    """Refuse ``(F, ny, nx)`` stacks that the per-field kernel would refuse."""
    if fields.shape[1] < 2 or fields.shape[2] < 2:
        raise ValueError("fields must be (F, n, n) with n >= 2")
    for a in range(3):
        if work.shape[a] != fields.shape[a]:
            raise ValueError("work must have the shape of fields")


@njit(cache=True, fastmath=False)
def diffuse(
    C: Array,
    held: Array,
    value: float,
    r: float,
    decay_dt: float,
    absorbing: bool,
    substeps: int,
    work: Array,
) -> None:
    """``substeps`` substeps of eq. 9 on one field, in place (``C`` and ``work`` must differ).

    Same semantics as :func:`crestrl.fields.diffusion.diffuse_reference`: held nodes are set
    to ``value`` before the first substep and after every substep (they win over an absorbing
    wall).

    Args:
        C: C-contiguous field ``C[iy, ix]``, shape ``(n, n)``, float32 or float64; updated.
        held: ``(K,)`` int64 flat indices ``iy * n + ix``; ``-1`` entries are ignored.
        value: held concentration C0.
        r: ``D dt / dx^2`` (at most 1/4, see ``check_stability``).
        decay_dt: ``k dt`` of the linear decay.
        absorbing: ``True`` for absorbing walls, ``False`` for zero-flux (mirror) walls.
        substeps: number of substeps, >= 0.
        work: scratch array with the shape and dtype of ``C``; its content is overwritten.
    """
    _diffuse_one(C, held, value, r, decay_dt, absorbing, substeps, work)


@njit(cache=True, fastmath=False, parallel=True)
def diffuse_others(
    fields: Array,
    table: Array,
    exclude: Array,
    value: float,
    r: float,
    decay_dt: float,
    absorbing: bool,
    substeps: int,
    work: Array,
) -> None:
    """Diffuse ``F`` fields in parallel; field ``f`` is held at every source except ``exclude[f]``.

    This gives each cell its own C3a field, made by all the *other* cells: field ``f`` is the
    field cell ``exclude[f]`` senses.

    Args:
        fields: ``(F, n, n)`` C-contiguous fields; updated in place.
        table: ``(S, K)`` int64 source nodes from :meth:`crestrl.fields.Grid.source_table`
            (``-1`` padded); a row of all ``-1`` is a source that holds nothing this step.
        exclude: ``(F,)`` int64 source index each field ignores; ``-1`` holds all sources.
        value, r, decay_dt, absorbing, substeps: as in :func:`diffuse`.
        work: ``(F, n, n)`` scratch array with the dtype of ``fields``.
    """
    F = fields.shape[0]
    S, K = table.shape
    if exclude.shape[0] != F:
        raise ValueError("diffuse_others: exclude must have one entry per field")
    # Checked here because an exception raised inside prange does not propagate cleanly.
    _check_stack(fields, work)
    for f in prange(F):
        held = np.full(S * K, -1, dtype=np.int64)
        m = 0
        for s in range(S):
            if s != exclude[f]:
                for j in range(K):
                    held[m] = table[s, j]
                    m += 1
        _diffuse_one(fields[f], held, value, r, decay_dt, absorbing, substeps, work[f])


@njit(cache=True, fastmath=False, parallel=True)
def diffuse_batch(
    fields: Array,
    held_per_field: Array,
    value: float,
    r: float,
    decay_dt: float,
    absorbing: bool,
    substeps: int,
    work: Array,
) -> None:
    """Diffuse ``F`` independent worlds in parallel, one field per world.

    Args:
        fields: ``(F, n, n)`` C-contiguous fields; updated in place.
        held_per_field: ``(F, K)`` int64 held nodes of each world, ``-1`` padded.
        value, r, decay_dt, absorbing, substeps: as in :func:`diffuse`.
        work: ``(F, n, n)`` scratch array with the dtype of ``fields``.
    """
    F = fields.shape[0]
    if held_per_field.shape[0] != F:
        raise ValueError("diffuse_batch: held_per_field must have one row per field")
    _check_stack(fields, work)  # here, not inside prange, where exceptions do not propagate
    for f in prange(F):
        _diffuse_one(fields[f], held_per_field[f], value, r, decay_dt, absorbing, substeps, work[f])


@njit(cache=True, fastmath=False)
def _node_gradient(C: Array, iy: int, ix: int, h: float, absorbing: bool) -> tuple[float, float]:
    """``(dC/dx, dC/dy)`` at node ``(iy, ix)``, as in ``gradient.nodal_gradient``."""
    ny, nx = C.shape
    gx: float
    gy: float
    if 0 < ix < nx - 1:
        gx = (np.float64(C[iy, ix + 1]) - np.float64(C[iy, ix - 1])) / (2.0 * h)
    elif not absorbing:
        gx = 0.0  # zero-flux wall: the mirror ghost cancels the central difference
    elif ix == 0:
        gx = (np.float64(C[iy, 1]) - np.float64(C[iy, 0])) / h
    else:
        gx = (np.float64(C[iy, ix]) - np.float64(C[iy, ix - 1])) / h
    if 0 < iy < ny - 1:
        gy = (np.float64(C[iy + 1, ix]) - np.float64(C[iy - 1, ix])) / (2.0 * h)
    elif not absorbing:
        gy = 0.0
    elif iy == 0:
        gy = (np.float64(C[1, ix]) - np.float64(C[0, ix])) / h
    else:
        gy = (np.float64(C[iy, ix]) - np.float64(C[iy - 1, ix])) / h
    return gx, gy


@njit(cache=True, fastmath=False)
def _gradient_point(C: Array, x: float, y: float, h: float, absorbing: bool) -> tuple[float, float]:
    ny, nx = C.shape
    if not (x == x and y == y):
        raise ValueError("points contain NaN")
    # Clip into the box, then find the lower-left node of the cell (the upper wall belongs to
    # the last cell, at fraction 1), exactly as the NumPy reference does.
    u = min(max(x, 0.0), (nx - 1) * h) / h
    v = min(max(y, 0.0), (ny - 1) * h) / h
    ix0 = min(int(np.floor(u)), nx - 2)
    iy0 = min(int(np.floor(v)), ny - 2)
    fx = u - ix0
    fy = v - iy0
    w00 = (1.0 - fx) * (1.0 - fy)
    w01 = fx * (1.0 - fy)
    w10 = (1.0 - fx) * fy
    w11 = fx * fy
    a0, a1 = _node_gradient(C, iy0, ix0, h, absorbing)
    b0, b1 = _node_gradient(C, iy0, ix0 + 1, h, absorbing)
    c0, c1 = _node_gradient(C, iy0 + 1, ix0, h, absorbing)
    d0, d1 = _node_gradient(C, iy0 + 1, ix0 + 1, h, absorbing)
    gx = w00 * a0 + w01 * b0 + w10 * c0 + w11 * d0
    gy = w00 * a1 + w01 * b1 + w10 * c1 + w11 * d1
    return gx, gy


@njit(cache=True, fastmath=False)
def gradient_at_nb(C: Array, points: Array, spacing: float, absorbing: bool) -> Array:
    """Compiled :func:`crestrl.fields.gradient.gradient_at`.

    Args:
        C: field ``C[iy, ix]``, shape ``(n, n)``.
        points: ``(M, 2)`` float64 points ``(x, y)``; clipped into the box.
        spacing: node distance.
        absorbing: ``True`` for one-sided wall differences, ``False`` for zero-flux walls.

    Returns:
        ``(M, 2)`` float64 array of ``(dC/dx, dC/dy)``.
    """
    M = points.shape[0]
    out = np.empty((M, 2), dtype=np.float64)
    for m in range(M):
        out[m, 0], out[m, 1] = _gradient_point(C, points[m, 0], points[m, 1], spacing, absorbing)
    return out


@njit(cache=True, fastmath=False)
def gradient_at_each_nb(fields: Array, points: Array, spacing: float, absorbing: bool) -> Array:
    """Compiled :func:`crestrl.fields.gradient.gradient_at_each`: field ``f`` at point ``f``.

    Args:
        fields: ``(F, n, n)`` fields.
        points: ``(F, 2)`` float64 points.
        spacing, absorbing: as in :func:`gradient_at_nb`.

    Returns:
        ``(F, 2)`` float64 array.
    """
    F = fields.shape[0]
    if points.shape[0] != F:
        raise ValueError("gradient_at_each_nb: need one point per field")
    out = np.empty((F, 2), dtype=np.float64)
    for f in range(F):
        out[f, 0], out[f, 1] = _gradient_point(
            fields[f], points[f, 0], points[f, 1], spacing, absorbing
        )
    return out
