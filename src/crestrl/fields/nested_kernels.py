"""Compiled (numba) twins of :mod:`crestrl.fields.nested`: the cheap C3a schemes of a batch.

:func:`advance_nested` advances, in one call, the per-cell fields of every sensing cell of every
world (coarse field, and window when the window array is not empty), building the source
tables itself from the cell positions (no Python loop over worlds or cells);
:func:`advance_coarse` advances one coarse field per world held at every secreting cell (the
shared field of the cheap schemes); :func:`nested_gradient` samples what each cell senses. They
agree with the NumPy reference to rounding (tests ask for 1e-12 in float64).

The FTCS sweeps reuse the padded layout, ghost refill, stencil and absorbing walls of
:mod:`crestrl.fields.ftcs`; only the holds differ: partial holds ``C + w (C0 - C)`` on the
coarse grid, and the window's edge ring held at values that change every substep.
"""

from __future__ import annotations

import math
from typing import Any

import numba
import numpy as np
import numpy.typing as npt
from numba import njit, prange

from crestrl.fields.ftcs import (
    ALIGN,
    FASTMATH,
    absorb,
    buffers,
    disk_row,
    disk_width,
    fill_ghosts,
    hold,
    layout,
    load,
    stencil,
    store,
)
from crestrl.fields.kernels import gradient_point
from crestrl.fields.nested import COVER_SAMPLES

__all__ = ["advance_coarse", "advance_nested", "nested_gradient"]

Array = npt.NDArray[Any]


@njit(cache=True)
def _cover_row(
    cx: float, cy: float, radius: float, n: int, h: float, nodes: Array, w: Array
) -> int:
    """Coarse nodes a disk covers in part and their covered fractions, as ``coverage_weights``."""
    s = COVER_SAMPLES
    reach = radius + h / 2
    ix0 = max(0, math.ceil((cx - reach) / h))
    ix1 = min(n - 1, math.floor((cx + reach) / h))
    iy0 = max(0, math.ceil((cy - reach) / h))
    iy1 = min(n - 1, math.floor((cy + reach) / h))
    m = 0
    for iy in range(iy0, iy1 + 1):
        for ix in range(ix0, ix1 + 1):
            count = 0
            for ky in range(s):
                dy = iy * h + h * ((ky + 0.5) / s - 0.5) - cy
                for kx in range(s):
                    dx = ix * h + h * ((kx + 0.5) / s - 0.5) - cx
                    if dy * dy + dx * dx <= radius * radius:
                        count += 1
            if count and m < nodes.shape[0]:
                nodes[m] = iy * n + ix
                w[m] = count / (s * s)
                m += 1
    for j in range(m, nodes.shape[0]):
        nodes[j] = -1
    return m


@njit(cache=True, inline="always")
def _hold_partial(buf: Array, nodes: Array, w: Array, v: Array, count: int) -> None:
    for j in range(count):
        i = nodes[j]
        buf[i] = buf[i] + w[j] * (v[j] - buf[i])


@njit(cache=True, inline="always")
def _hold_edges(buf: Array, edges: Array, e0: Array, e1: Array, count: int, s: float) -> None:
    for j in range(count):
        buf[edges[j]] = e0[j] + s * (e1[j] - e0[j])


@njit(cache=True, fastmath=FASTMATH)
def _run_partial(
    C: Array,
    nodes: Array,
    w: Array,
    v: Array,
    count: int,
    r: float,
    decay_dt: float,
    absorbing: bool,
    substeps: int,
    scratch: Array,
) -> None:
    """``kernels._run`` with partial holds: ``nodes[:count]`` (scratch indices) weighted ``w``
    toward the values ``v``."""
    ny, nx = C.shape
    coef = np.empty(2, dtype=C.dtype)
    coef[0] = r
    coef[1] = 1.0 - 4.0 * r - decay_dt
    rr, aa = coef[0], coef[1]
    zero = aa - aa
    p, lo, span, _ = layout(ny, nx, C.itemsize)
    size = (ny + 2) * p + 2 * (ALIGN // C.itemsize)
    A, B = buffers(scratch, span, size)
    load(C, A, B, p, lo, zero)
    _hold_partial(A, nodes, w, v, count)
    for it in range(substeps):
        # Two spelled-out branches, as in kernels._run: swapping the buffers through a tuple
        # keeps LLVM from vectorising the sweep.
        if it % 2 == 0:
            fill_ghosts(A, ny, nx, p, lo)
            stencil(A, B, ny, p, lo, rr, aa)
            if absorbing:
                absorb(B, ny, nx, p, lo, zero)
            _hold_partial(B, nodes, w, v, count)
        else:
            fill_ghosts(B, ny, nx, p, lo)
            stencil(B, A, ny, p, lo, rr, aa)
            if absorbing:
                absorb(A, ny, nx, p, lo, zero)
            _hold_partial(A, nodes, w, v, count)
    store(C, B if substeps % 2 == 1 else A, p, lo)


@njit(cache=True, fastmath=FASTMATH)
def _run_window(
    C: Array,
    nodes: Array,
    values: Array,
    count: int,
    edges: Array,
    e0: Array,
    e1: Array,
    n_edges: int,
    r: float,
    decay_dt: float,
    absorbing: bool,
    walls: bool,
    substeps: int,
    scratch: Array,
) -> None:
    """``kernels._run`` on a window: ``edges[:n_edges]`` (scratch indices) are held at
    ``e0 + s (e1 - e0)`` after the fraction ``s`` of the substeps, then the sources
    (``nodes[:count]`` at ``values[:count]``).

    The mirror ghosts are refilled only when the window touches a box wall (``walls``): on the
    other sides they feed only edge nodes, which the edge hold overwrites. ``scratch`` must
    hold finite values (it is allocated zeroed), as the ghosts are then never written.
    """
    ny, nx = C.shape
    coef = np.empty(2, dtype=C.dtype)
    coef[0] = r
    coef[1] = 1.0 - 4.0 * r - decay_dt
    rr, aa = coef[0], coef[1]
    zero = aa - aa
    p, lo, span, _ = layout(ny, nx, C.itemsize)
    size = (ny + 2) * p + 2 * (ALIGN // C.itemsize)
    A, B = buffers(scratch, span, size)
    load(C, A, B, p, lo, zero)
    for j in range(n_edges):
        A[edges[j]] = e0[j]
    hold(A, nodes, values, count)
    for it in range(substeps):
        s = (it + 1) / substeps
        if it % 2 == 0:
            if walls:
                fill_ghosts(A, ny, nx, p, lo)
            stencil(A, B, ny, p, lo, rr, aa)
            if absorbing:
                absorb(B, ny, nx, p, lo, zero)
            _hold_edges(B, edges, e0, e1, n_edges, s)
            hold(B, nodes, values, count)
        else:
            if walls:
                fill_ghosts(B, ny, nx, p, lo)
            stencil(B, A, ny, p, lo, rr, aa)
            if absorbing:
                absorb(A, ny, nx, p, lo, zero)
            _hold_edges(A, edges, e0, e1, n_edges, s)
            hold(A, nodes, values, count)
    store(C, B if substeps % 2 == 1 else A, p, lo)


@njit(cache=True, fastmath=False)
def _interp(C: Array, x: float, y: float, h: float) -> float:
    """Bilinear value of node field ``C`` at ``(x, y)``, as ``gradient.interpolate``."""
    ny, nx = C.shape
    u = min(max(x, 0.0), (nx - 1) * h) / h
    v = min(max(y, 0.0), (ny - 1) * h) / h
    ix0 = min(int(np.floor(u)), nx - 2)
    iy0 = min(int(np.floor(v)), ny - 2)
    fx = u - ix0
    fy = v - iy0
    return (
        (1.0 - fx) * (1.0 - fy) * np.float64(C[iy0, ix0])
        + fx * (1.0 - fy) * np.float64(C[iy0, ix0 + 1])
        + (1.0 - fx) * fy * np.float64(C[iy0 + 1, ix0])
        + fx * fy * np.float64(C[iy0 + 1, ix0 + 1])
    )


@njit(cache=True)
def _origin(x: float, y: float, half: int, n: int, h: float) -> tuple[int, int]:
    size = 2 * half + 1
    ox = min(max(math.floor(x / h + 0.5) - half, 0), n - size)
    oy = min(max(math.floor(y / h + 0.5) - half, 0), n - size)
    return oy, ox


@njit(cache=True)
def _edges(n: int, size: int, oy: int, ox: int, out: Array) -> int:
    """Local flat indices of the held edge nodes, in the order of ``nested.window_edges``."""
    last = size - 1
    left, right = ox > 0, ox + last < n - 1
    below, above = oy > 0, oy + last < n - 1
    m = 0
    for part in range(4):
        if part < 2:
            lo_k, hi_k = 0, size
        else:
            lo_k, hi_k = 1, last
        for k in range(lo_k, hi_k):
            if part == 0:
                iy, ix = 0, k
            elif part == 1:
                iy, ix = last, k
            elif part == 2:
                iy, ix = k, 0
            else:
                iy, ix = k, last
            if (
                (ix == 0 and left)
                or (ix == last and right)
                or (iy == 0 and below)
                or (iy == last and above)
            ):
                out[m] = iy * size + ix
                m += 1
    return m


@njit(cache=True, parallel=True)
def _advance_nested_nb(
    positions: Array,
    secreting: Array,
    advance: Array,
    mask: Array,
    coarse: Array,
    window: Array,
    origin: Array,
    n: int,
    h: float,
    hc: float,
    radius: float,
    values: Array,
    r_coarse: float,
    decay_coarse: float,
    r_window: float,
    decay_window: float,
    absorbing: bool,
    coarse_substeps: int,
    window_substeps: int,
    chunks: int,
) -> None:
    B, F = advance.shape
    N = positions.shape[1]
    nC = coarse.shape[2]
    size = window.shape[2]
    half = (size - 1) // 2
    # Source tables once per world: coarse nodes and weights, window-grid disk nodes.
    kc = disk_width(radius, hc)
    kf = disk_width(radius, h)
    c_nodes = np.full((B, N, kc), -1, dtype=np.int64)
    c_w = np.zeros((B, N, kc), dtype=coarse.dtype)
    f_nodes = np.full((B, N, kf), -1, dtype=np.int64)
    f_iy = np.empty((B, N, kf), dtype=np.int64)
    f_ix = np.empty((B, N, kf), dtype=np.int64)
    c_count = np.zeros((B, N), dtype=np.int64)
    f_count = np.zeros((B, N), dtype=np.int64)
    for b in range(B):
        for j in range(N):
            if secreting[b, j]:
                c_count[b, j] = _cover_row(
                    positions[b, j, 0], positions[b, j, 1], radius, nC, hc, c_nodes[b, j], c_w[b, j]
                )
                if size:
                    m = disk_row(
                        positions[b, j, 0], positions[b, j, 1], radius, n, h, f_nodes[b, j]
                    )
                    f_count[b, j] = m
                    for k in range(m):
                        f_iy[b, j, k] = f_nodes[b, j, k] // n
                        f_ix[b, j, k] = f_nodes[b, j, k] % n
    pc, loc, _, need_c = layout(nC, nC, coarse.itemsize)
    chunks = max(1, min(chunks, B * F))
    sc = np.empty((chunks, need_c), dtype=coarse.dtype)
    best = np.zeros((chunks, nC * nC), dtype=coarse.dtype)  # w v of the chosen source
    best_w = np.zeros((chunks, nC * nC), dtype=coarse.dtype)
    best_v = np.zeros((chunks, nC * nC), dtype=coarse.dtype)
    hold_idx = np.empty((chunks, nC * nC), dtype=np.int64)
    hold_nodes = np.empty((chunks, nC * nC), dtype=np.uint64)
    hold_w = np.empty((chunks, nC * nC), dtype=coarse.dtype)
    hold_v = np.empty((chunks, nC * nC), dtype=coarse.dtype)
    cval = np.empty(N, dtype=coarse.dtype)
    wval = np.empty(N, dtype=window.dtype)
    for j in range(N):
        cval[j] = values[j]
        wval[j] = values[j]
    ws = max(size, 2)
    pw, low, _, need_w = layout(ws, ws, window.itemsize)
    sw = np.zeros((chunks, need_w), dtype=window.dtype)
    tmp = np.empty((chunks, ws * ws), dtype=window.dtype)
    mark = np.zeros((chunks, ws * ws), dtype=np.bool_)
    w_nodes = np.empty((chunks, ws * ws), dtype=np.uint64)
    w_val = np.empty((chunks, ws * ws), dtype=window.dtype)
    w_slot = np.empty((chunks, ws * ws), dtype=np.int64)
    w_loc = np.empty((chunks, ws * ws), dtype=np.int64)
    e_loc = np.empty((chunks, 4 * ws), dtype=np.int64)
    e_idx = np.empty((chunks, 4 * ws), dtype=np.uint64)
    e0 = np.empty((chunks, 4 * ws), dtype=window.dtype)
    e1 = np.empty((chunks, 4 * ws), dtype=window.dtype)
    for c in prange(chunks):
        for t in range(c, B * F, chunks):
            b = t // F
            f = t % F
            if not advance[b, f]:
                continue
            # Partial holds of the sources of field f: per coarse node the source with the
            # largest weight times value (the largest weight when every value is the same).
            m = 0
            for j in range(N):
                if not (secreting[b, j] and mask[f, j] and values[j] > 0):
                    continue
                for k in range(c_count[b, j]):
                    node = c_nodes[b, j, k]
                    if best[c, node] == 0:
                        hold_idx[c, m] = node
                        m += 1
                    score = c_w[b, j, k] * cval[j]
                    if score > best[c, node]:
                        best[c, node] = score
                        best_w[c, node] = c_w[b, j, k]
                        best_v[c, node] = cval[j]
            for k in range(m):
                node = hold_idx[c, k]
                hold_nodes[c, k] = loc + (node // nC) * pc + node % nC
                hold_w[c, k] = best_w[c, node]
                hold_v[c, k] = best_v[c, node]
                best[c, node] = 0
            C = coarse[b, f]
            if size:
                x, y = positions[b, f, 0], positions[b, f, 1]
                oy, ox = _origin(x, y, half, n, h)
                ne = _edges(n, size, oy, ox, e_loc[c])
                for k in range(ne):
                    q = e_loc[c, k]
                    e0[c, k] = _interp(C, (ox + q % size) * h, (oy + q // size) * h, hc)
                # Shift the window to its new origin; the nodes it gains come from the coarse field.
                Wf = window[b, f]
                py, px = origin[b, f, 0], origin[b, f, 1]
                for iy in range(size):
                    for ix in range(size):
                        jy, jx = iy + oy - py, ix + ox - px
                        if py >= 0 and 0 <= jy < size and 0 <= jx < size:
                            tmp[c, iy * size + ix] = Wf[jy, jx]
                        else:
                            tmp[c, iy * size + ix] = _interp(C, (ox + ix) * h, (oy + iy) * h, hc)
                for iy in range(size):
                    for ix in range(size):
                        Wf[iy, ix] = tmp[c, iy * size + ix]
                origin[b, f, 0] = oy
                origin[b, f, 1] = ox
            _run_partial(
                C,
                hold_nodes[c],
                hold_w[c],
                hold_v[c],
                m,
                r_coarse,
                decay_coarse,
                absorbing,
                coarse_substeps,
                sc[c],
            )
            if not size:
                continue
            for k in range(ne):
                q = e_loc[c, k]
                e1[c, k] = _interp(C, (ox + q % size) * h, (oy + q // size) * h, hc)
                e_idx[c, k] = low + (q // size) * pw + q % size
            # The other cells' disk nodes inside the window, once each, at the largest value.
            # The origin is read back from memory: numba's parfor lowering lost the value of
            # ox in this loop (it read 0) once _run_partial took per-node values.
            oy = origin[b, f, 0]
            ox = origin[b, f, 1]
            cnt = 0
            reach = radius + h
            for j in range(N):
                if not (secreting[b, j] and mask[f, j] and values[j] > 0):
                    continue
                # Disks that cannot reach the window hold none of its nodes.
                qx, qy = positions[b, j, 0], positions[b, j, 1]
                if qx < ox * h - reach or qx > (ox + size - 1) * h + reach:
                    continue
                if qy < oy * h - reach or qy > (oy + size - 1) * h + reach:
                    continue
                for k in range(f_count[b, j]):
                    iy = f_iy[b, j, k] - oy
                    ix = f_ix[b, j, k] - ox
                    if not (0 <= iy < size and 0 <= ix < size):
                        continue
                    node = iy * size + ix
                    if mark[c, node]:
                        at = w_slot[c, node]
                        if wval[j] > w_val[c, at]:
                            w_val[c, at] = wval[j]
                    else:
                        mark[c, node] = True
                        w_slot[c, node] = cnt
                        w_loc[c, cnt] = node
                        w_nodes[c, cnt] = low + iy * pw + ix
                        w_val[c, cnt] = wval[j]
                        cnt += 1
            for k in range(cnt):
                mark[c, w_loc[c, k]] = False
            _run_window(
                window[b, f],
                w_nodes[c],
                w_val[c],
                cnt,
                e_idx[c],
                e0[c],
                e1[c],
                ne,
                r_window,
                decay_window,
                absorbing,
                ne < 4 * (size - 1),
                window_substeps,
                sw[c],
            )


def _per_cell(value: float | Array, n: int) -> Array:
    """``value`` as ``(n,)`` float64, one held value per cell."""
    out = np.ascontiguousarray(np.broadcast_to(np.asarray(value, dtype=np.float64), (n,)))
    return out


def advance_nested(
    positions: Array,
    secreting: Array,
    advance: Array,
    mask: Array,
    coarse: Array,
    window: Array,
    origin: Array,
    *,
    n: int,
    spacing: float,
    coarse_spacing: float,
    radius: float,
    value: float | Array,
    r_coarse: float,
    decay_coarse: float,
    r_window: float,
    decay_window: float,
    absorbing: bool,
    coarse_substeps: int,
    window_substeps: int,
) -> None:
    """One particle step of the per-cell fields of every world, in place.

    Field ``f`` of world ``b`` belongs to the cell ``f`` (the first F cells sense) and holds the
    disks of the cells ``j`` with ``secreting[b, j] and mask[f, j]`` at ``value`` (one for all,
    or ``(N,)``, one per cell; a cell of value 0 holds nothing). A window node two disks share
    is held at the larger value; a coarse node at the value of the disk with the largest
    covered fraction times value.

    Args:
        positions: ``(B, N, 2)`` cell centres at the end of the step.
        secreting: ``(B, N)`` cells that hold their disk (not removed).
        advance: ``(B, F)`` fields to advance (the others stay as they are).
        mask: ``(F, N)`` sources of each field (False on the cell itself).
        coarse: ``(B, F, nc, nc)`` coarse fields; updated.
        window: ``(B, F, 2 w + 1, 2 w + 1)`` windows of the ``n x n`` grid, or ``(B, F, 0, 0)``
            for the coarse scheme; updated.
        origin: ``(B, F, 2)`` int64 ``(oy, ox)`` of each window, ``-1`` before the first step.
        r_coarse, decay_coarse, r_window, decay_window: ``D dt / h^2`` and ``k dt`` per substep.
    """
    _advance_nested_nb(
        positions,
        secreting,
        advance,
        mask,
        coarse,
        window,
        origin,
        n,
        spacing,
        coarse_spacing,
        radius,
        _per_cell(value, positions.shape[1]),
        r_coarse,
        decay_coarse,
        r_window,
        decay_window,
        absorbing,
        coarse_substeps,
        window_substeps,
        numba.get_num_threads(),
    )


def advance_coarse(
    positions: Array,
    secreting: Array,
    worlds: Array,
    fields: Array,
    *,
    coarse_spacing: float,
    radius: float,
    value: float | Array,
    r: float,
    decay_dt: float,
    absorbing: bool,
    substeps: int,
) -> None:
    """One particle step of one coarse field per world, ``(B, nc, nc)``, held in part at every
    secreting cell (the shared field of the cheap schemes); in place, for the ``worlds`` (B,)
    marked True. ``value``: as in :func:`advance_nested`."""
    B, N = secreting.shape
    _advance_nested_nb(
        positions,
        secreting,
        np.ascontiguousarray(worlds, dtype=np.bool_).reshape(B, 1),
        np.ones((1, N), dtype=np.bool_),
        fields.reshape(B, 1, *fields.shape[1:]),
        np.empty((B, 1, 0, 0), dtype=fields.dtype),
        np.full((B, 1, 2), -1, dtype=np.int64),
        2,
        coarse_spacing,
        coarse_spacing,
        radius,
        _per_cell(value, N),
        r,
        decay_dt,
        r,
        decay_dt,
        absorbing,
        substeps,
        0,
        numba.get_num_threads(),
    )


@njit(cache=True, fastmath=False)
def nested_gradient(
    coarse: Array, window: Array, origin: Array, points: Array, h: float, hc: float, absorbing: bool
) -> Array:
    """``(B, F, 2)`` gradient each cell senses, as ``nested.nested_gradient_reference``.

    ``points`` (B, F, 2) are the sensing cells' centres; ``window`` may be ``(B, F, 0, 0)``.
    """
    B, F = coarse.shape[0], coarse.shape[1]
    out = np.empty((B, F, 2), dtype=np.float64)
    size = window.shape[2]
    for b in range(B):
        for f in range(F):
            x, y = points[b, f, 0], points[b, f, 1]
            if size and origin[b, f, 0] >= 0:
                gx, gy = gradient_point(
                    window[b, f], x - origin[b, f, 1] * h, y - origin[b, f, 0] * h, h, absorbing
                )
            else:
                gx, gy = gradient_point(coarse[b, f], x, y, hc, absorbing)
            out[b, f, 0] = gx
            out[b, f, 1] = gy
    return out
