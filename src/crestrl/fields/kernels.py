"""Compiled (numba) kernels for the diffusion scheme of eq. 9 and for gradient sampling.

Every kernel here has a readable NumPy reference it is tested against:
:func:`diffuse`, :func:`diffuse_others` and :func:`diffuse_batch` reproduce
:func:`crestrl.fields.diffusion.diffuse_reference` to rounding (the tests ask for 1e-12 in
float64; the difference after hundreds of substeps is about 1e-15), and
:func:`gradient_at` / :func:`gradient_at_each` reproduce
:func:`crestrl.fields.gradient.gradient_at_reference` /
:func:`~crestrl.fields.gradient.gradient_at_each_reference` to the last bit.

Conventions: fields are C-contiguous ``C[iy, ix]`` arrays of shape ``(n, n)`` (float32 or
float64); held nodes are flat indices ``iy * n + ix`` where ``-1`` entries are padding; the
boundary is passed as ``absorbing: bool`` (``False`` = zero-flux mirror walls). Arithmetic is
done in the field's dtype, so float32 fields stay in float32 throughout.

How the diffusion kernels are fast (measured by ``crestrl bench``): the FTCS update is written
as ``a C + r ((W + E) + (S + N))`` with ``a = 1 - 4 r - k dt``, five floating-point operations
per node instead of the reference's ten, with fused multiply-add allowed (``fastmath`` is
limited to ``contract``: no reassociation, no assumptions about NaN or infinity; it is set on
``_run`` itself, because a function inlined with ``inline="always"`` is compiled with its
caller's flags). The field is copied once per call into a padded scratch layout: one ghost
column on each side of every row, one ghost row above and below, rows padded to 32 bytes.
Before each substep the ghosts are refilled with the mirror images (``C_{-1} = C_1``; columns
from the top row down, so the sweep, which starts at the bottom, first reads the oldest
stores), so the walls need no special case and one branch-free loop over all rows updates every
node, which LLVM vectorises with aligned rows (AVX2; 512-bit AVX-512 where
``crestrl._numba_setup`` enabled it before numba was imported, about 5 % faster in float32).
Only the scratch cells that the sweep reads and nothing writes are cleared per call (ghost rows
and padding), not the whole scratch. The two scratch buffers sit at a distance that keeps
stores and loads of the loop apart modulo 4 KiB, which otherwise stalls loads on false store
dependencies. Indices inside loops are a loop variable plus a small constant (views, unsigned
held indices), so numba emits no negative-index wraparound code there.

Settled fields: a field whose held nodes stay where they are converges, and after a few
thousand particle steps one substep leaves it bit for bit as it was (the 3.3 followers under the
paper's rule jitter in clusters that hold the same nodes). Every kernel here then skips the rest
of that field's substeps, which would store the same bits; the check costs one comparison pass
after the first substep. :func:`diffuse_sources` can run them all instead (``settle``; the
world's ``settle_c3a``), to show that the fields are the same and to time the difference.

The building blocks (layout, ghosts, stencil, holds) live in :mod:`crestrl.fields.ftcs`.

The kernels trust their arguments (no shape checks beyond what is needed for memory safety);
use :func:`crestrl.fields.diffusion.check_stability` to obtain a valid ``r``.
"""

from __future__ import annotations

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
    held_nodes,
    hold,
    layout,
    load,
    settled,
    stencil,
    store,
)

__all__ = [
    "diffuse",
    "diffuse_batch",
    "diffuse_others",
    "diffuse_sources",
    "gradient_at",
    "gradient_at_each",
    "source_tables",
]

Array = npt.NDArray[Any]


@njit(cache=True)
def source_tables(positions: Array, secreting: Array, radius: float, n: int, h: float) -> Array:
    """Held nodes of every cell of every world: the ``tables`` of :func:`diffuse_sources`.

    Row ``[b, j]`` lists the nodes :meth:`crestrl.fields.grid.Grid.disk_nodes` gives for
    ``positions[b, j]`` (in its order), padded with ``-1``; a cell not ``secreting`` holds
    nothing (a row of ``-1``). The compiled twin of one ``Grid.source_table`` per world.

    Args:
        positions: ``(B, N, 2)`` float64 cell centres.
        secreting: ``(B, N)`` bool, the cells that are sources.
        radius: disk radius.
        n, h: nodes per side and spacing of the grid.

    Returns:
        ``(B, N, K)`` int64, ``K`` the most nodes a disk can hold (``disk_width``).
    """
    B, N = secreting.shape
    out = np.full((B, N, disk_width(radius, h)), -1, dtype=np.int64)
    for b in range(B):
        for j in range(N):
            if secreting[b, j]:
                disk_row(positions[b, j, 0], positions[b, j, 1], radius, n, h, out[b, j])
    return out


# ``fastmath`` here, not only on ``stencil``: a function inlined with ``inline="always"`` is
# compiled with its caller's flags, so without it the stencil would get no FMA.
@njit(cache=True, fastmath=FASTMATH)
def _run(
    C: Array,
    nodes: Array,
    values: Array,
    count: int,
    r: float,
    decay_dt: float,
    absorbing: bool,
    substeps: int,
    scratch: Array,
    settle: bool,
) -> bool:
    """``substeps`` substeps on ``C`` through the padded scratch (see the module docstring).

    ``nodes[:count]`` are held nodes as scratch indices (from :func:`held_nodes`), held at
    ``values[:count]`` (``C``'s dtype); ``scratch`` is a 1-D array of ``C``'s dtype with at
    least ``layout(...)[3]`` entries. With ``settle``, a field that the first substep leaves
    bit for bit as it was is settled: the other substeps are skipped, as they would store
    the same bits (:func:`crestrl.fields.ftcs.settled`). Returns whether it was.
    """
    ny, nx = C.shape
    # Scalars in the field's dtype: a float64 r would silently promote float32 arithmetic.
    coef = np.empty(2, dtype=C.dtype)
    coef[0] = r
    coef[1] = 1.0 - 4.0 * r - decay_dt
    rr, aa = coef[0], coef[1]
    zero = aa - aa
    p, lo, span, _ = layout(ny, nx, C.itemsize)
    size = (ny + 2) * p + 2 * (ALIGN // C.itemsize)
    A, B = buffers(scratch, span, size)
    load(C, A, B, p, lo, zero)
    hold(A, nodes, values, count)
    for it in range(substeps):
        # Double buffering: even substeps go A -> B, odd ones B -> A.
        if it % 2 == 0:
            fill_ghosts(A, ny, nx, p, lo)
            stencil(A, B, ny, p, lo, rr, aa)
            if absorbing:
                absorb(B, ny, nx, p, lo, zero)
            hold(B, nodes, values, count)
            if it == 0 and settle and substeps > 1 and settled(A, B, ny, nx, p, lo):
                store(C, B, p, lo)
                return True
        else:
            fill_ghosts(B, ny, nx, p, lo)
            stencil(B, A, ny, p, lo, rr, aa)
            if absorbing:
                absorb(A, ny, nx, p, lo, zero)
            hold(A, nodes, values, count)
    store(C, B if substeps % 2 == 1 else A, p, lo)
    return False


@njit(cache=True)
def _check_one(C: Array) -> None:
    ny, nx = C.shape
    if ny < 2 or nx < 2:
        raise ValueError("diffuse: C must be at least 2 x 2")


@njit(cache=True)
def _check_stack(fields: Array) -> None:
    """Refuse ``(F, ny, nx)`` stacks that the per-field kernel would refuse."""
    if fields.shape[1] < 2 or fields.shape[2] < 2:
        raise ValueError("fields must be (F, n, n) with n >= 2")


@njit(cache=True)
def diffuse(
    C: Array,
    held: Array,
    value: float,
    r: float,
    decay_dt: float,
    absorbing: bool,
    substeps: int,
) -> None:
    """``substeps`` substeps of eq. 9 on one field, in place.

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

    The kernel keeps its own padded scratch; callers pass no work buffer.
    """
    _check_one(C)
    ny, nx = C.shape
    p, lo, _, need = layout(ny, nx, C.itemsize)
    nodes = np.empty(held.shape[0], dtype=np.uint64)
    count = held_nodes(held, ny, nx, p, lo, nodes)
    values = np.full(count, value, dtype=C.dtype)
    _run(C, nodes, values, count, r, decay_dt, absorbing, substeps, np.empty(need, C.dtype), True)


@njit(cache=True, parallel=True)
def _diffuse_others_nb(
    fields: Array,
    table: Array,
    exclude: Array,
    value: float,
    r: float,
    decay_dt: float,
    absorbing: bool,
    substeps: int,
    chunks: int,
) -> None:
    F = fields.shape[0]
    S, K = table.shape
    if exclude.shape[0] != F:
        raise ValueError("diffuse_others: exclude must have one entry per field")
    # Checked here because an exception raised inside prange does not propagate cleanly.
    _check_stack(fields)
    ny, nx = fields.shape[1], fields.shape[2]
    p, lo, _, need = layout(ny, nx, fields.itemsize)
    # One scratch per chunk of fields, allocated here rather than per field in the loop.
    chunks = max(1, min(chunks, F))
    scratch = np.empty((chunks, need), dtype=fields.dtype)
    nodes = np.empty((chunks, S * K), dtype=np.uint64)
    held = np.empty((chunks, S * K), dtype=np.int64)
    values = np.full(S * K, value, dtype=fields.dtype)
    for c in prange(chunks):
        for f in range(c, F, chunks):
            m = 0
            for s in range(S):
                if s != exclude[f]:
                    for j in range(K):
                        held[c, m] = table[s, j]
                        m += 1
            count = held_nodes(held[c, :m], ny, nx, p, lo, nodes[c])
            work = scratch[c]
            _run(fields[f], nodes[c], values, count, r, decay_dt, absorbing, substeps, work, True)


def diffuse_others(
    fields: Array,
    table: Array,
    exclude: Array,
    value: float,
    r: float,
    decay_dt: float,
    absorbing: bool,
    substeps: int,
) -> None:
    """Diffuse ``F`` fields in parallel; field ``f`` is held at every source except ``exclude[f]``.

    This gives each cell its own C3a field, made by all the *other* cells: field ``f`` is the
    field cell ``exclude[f]`` senses. The fields are split into one chunk per numba thread
    (``numba.get_num_threads()``), each with its own scratch.

    Args:
        fields: ``(F, n, n)`` C-contiguous fields; updated in place.
        table: ``(S, K)`` int64 source nodes from :meth:`crestrl.fields.Grid.source_table`
            (``-1`` padded); a row of all ``-1`` is a source that holds nothing this step.
        exclude: ``(F,)`` int64 source index each field ignores; ``-1`` holds all sources.
        value, r, decay_dt, absorbing, substeps: as in :func:`diffuse`.
    """
    # The thread count is read here: numba.get_num_threads() inside a compiled function
    # would stop numba from caching it.
    _diffuse_others_nb(
        fields,
        table,
        exclude,
        value,
        r,
        decay_dt,
        absorbing,
        substeps,
        numba.get_num_threads(),
    )


@njit(cache=True, parallel=True)
def _diffuse_batch_nb(
    fields: Array,
    held_per_field: Array,
    value: float,
    r: float,
    decay_dt: float,
    absorbing: bool,
    substeps: int,
    chunks: int,
) -> None:
    F = fields.shape[0]
    if held_per_field.shape[0] != F:
        raise ValueError("diffuse_batch: held_per_field must have one row per field")
    _check_stack(fields)  # here, not inside prange, where exceptions do not propagate
    ny, nx = fields.shape[1], fields.shape[2]
    p, lo, _, need = layout(ny, nx, fields.itemsize)
    chunks = max(1, min(chunks, F))
    scratch = np.empty((chunks, need), dtype=fields.dtype)
    nodes = np.empty((chunks, held_per_field.shape[1]), dtype=np.uint64)
    values = np.full(held_per_field.shape[1], value, dtype=fields.dtype)
    for c in prange(chunks):
        for f in range(c, F, chunks):
            count = held_nodes(held_per_field[f], ny, nx, p, lo, nodes[c])
            work = scratch[c]
            _run(fields[f], nodes[c], values, count, r, decay_dt, absorbing, substeps, work, True)


def diffuse_batch(
    fields: Array,
    held_per_field: Array,
    value: float,
    r: float,
    decay_dt: float,
    absorbing: bool,
    substeps: int,
) -> None:
    """Diffuse ``F`` independent worlds in parallel, one field per world.

    The worlds are split into one chunk per numba thread (``numba.get_num_threads()``).

    Args:
        fields: ``(F, n, n)`` C-contiguous fields; updated in place.
        held_per_field: ``(F, K)`` int64 held nodes of each world, ``-1`` padded.
        value, r, decay_dt, absorbing, substeps: as in :func:`diffuse`.
    """
    _diffuse_batch_nb(
        fields,
        held_per_field,
        value,
        r,
        decay_dt,
        absorbing,
        substeps,
        numba.get_num_threads(),
    )


#: Columns of a job row of :func:`diffuse_sources`.
JOB_FIELD, JOB_WORLD, JOB_TABLE, JOB_SLOT, JOB_EXCLUDE, JOB_STOP = range(6)
#: ``JOB_FIELD`` values: which stack the job's field lives in.
SHARED, LEADERS, OWN = 0, 1, 2
# Chunks per numba thread of diffuse_sources: several, so that a thread the OS keeps waiting
# holds back one small chunk while the other threads take the rest (numba hands chunks out
# one at a time, see diffuse_sources).
_CHUNKS_PER_THREAD = 4


@njit(cache=True, parallel=True)
def _diffuse_sources_nb(
    shared: Array,
    leaders: Array,
    own: Array,
    tables: Array,
    jobs: Array,
    values: Array,
    r: float,
    decay_dt: float,
    absorbing: bool,
    substeps: int,
    chunks: int,
    settle: bool,
) -> int:
    J = jobs.shape[0]
    _, S, K = tables.shape
    if values.shape[0] != S:
        raise ValueError("diffuse_sources: values must have one entry per source")
    _check_stack(shared)  # here, not inside prange, where exceptions do not propagate
    ny, nx = shared.shape[1], shared.shape[2]
    if leaders.shape[1:] != shared.shape[1:] or own.shape[2:] != shared.shape[1:]:
        raise ValueError("diffuse_sources: every field must have the shape of the shared ones")
    for j in range(J):  # memory safety: every index a job holds is checked once, here
        kind = jobs[j, JOB_FIELD]
        b = jobs[j, JOB_WORLD]
        if kind == SHARED:
            ok = b < shared.shape[0]
        elif kind == LEADERS:
            ok = b < leaders.shape[0]
        elif kind == OWN:
            ok = b < own.shape[0] and 0 <= jobs[j, JOB_SLOT] < own.shape[1]
        else:
            ok = False
        t = jobs[j, JOB_TABLE]
        ok = ok and b >= 0 and 0 <= t < tables.shape[0] and 0 <= jobs[j, JOB_STOP] <= S
        if not ok:
            raise ValueError("diffuse_sources: a job names a field or table that does not exist")
    p, lo, _, need = layout(ny, nx, shared.itemsize)
    chunks = max(1, min(chunks, J))
    scratch = np.empty((chunks, need), dtype=shared.dtype)
    nodes = np.empty((chunks, S * K), dtype=np.uint64)
    held = np.empty((chunks, S * K), dtype=shared.dtype)  # the value of each held node
    # Sources in increasing value (stable): a node two disks share keeps the larger value.
    order = np.argsort(values, kind="mergesort")
    size = ny * nx
    settled_jobs = np.zeros(chunks, dtype=np.int64)
    for c in prange(chunks):
        for j in range(c, J, chunks):
            kind = jobs[j, JOB_FIELD]
            b = jobs[j, JOB_WORLD]
            t = jobs[j, JOB_TABLE]
            exclude = jobs[j, JOB_EXCLUDE]
            stop = jobs[j, JOB_STOP]
            m = 0
            for q in range(S):
                s = order[q]
                if s < stop and s != exclude and values[s] > 0:  # 0: secretes nothing
                    for k in range(K):
                        h = tables[t, s, k]
                        if 0 <= h < size:
                            nodes[c, m] = lo + (h // nx) * p + h % nx
                            held[c, m] = values[s]
                            m += 1
            if kind == SHARED:
                field = shared[b]
            elif kind == LEADERS:
                field = leaders[b]
            else:
                field = own[b, jobs[j, JOB_SLOT]]
            if _run(
                field, nodes[c], held[c], m, r, decay_dt, absorbing, substeps, scratch[c], settle
            ):
                settled_jobs[c] += 1
    return int(settled_jobs.sum())


def diffuse_sources(
    shared: Array,
    leaders: Array,
    own: Array,
    tables: Array,
    jobs: Array,
    values: Array,
    r: float,
    decay_dt: float,
    absorbing: bool,
    substeps: int,
    *,
    settle: bool = True,
) -> int:
    """Every C3a field of a batch of worlds in one parallel call, each held at its sources.

    One job per field. Job ``j`` (a row of ``jobs``) diffuses the field named by its
    ``JOB_FIELD`` and ``JOB_WORLD`` columns (``shared[b]``, ``leaders[b]`` or
    ``own[b, slot]``), held at the sources ``s < stop``, ``s != exclude`` of table
    ``tables[t]``; each field is exactly what :func:`diffuse` gives with those held nodes, so
    the results do not depend on how the jobs are grouped or ordered. The jobs are split into
    a few chunks per numba thread (``numba.get_num_threads()``), each with its own scratch,
    and numba hands the chunks out one at a time (chunk size 1), so the threads share the work
    as they come free rather than in fixed halves.

    Args:
        shared, leaders: ``(B, n, n)`` field stacks (``leaders`` may hold no field, ``(0, n,
            n)``, when no job names it); updated in place.
        own: ``(B, F, n, n)`` per-cell fields (or ``(0, 0, n, n)``); updated in place.
        tables: ``(T, S, K)`` int64 source tables (:meth:`crestrl.fields.Grid.source_table`
            per world, ``-1`` padded; a row of ``-1`` holds nothing).
        jobs: ``(J, 6)`` int64 rows ``(field, world, table, slot, exclude, stop)``; the
            ``JOB_*`` constants name the columns and ``SHARED``, ``LEADERS``, ``OWN`` the
            field kinds; ``exclude = -1`` holds every source below ``stop``.
        values: the value each source holds its nodes at, ``(S,)`` or one for all; a node
            that two sources hold keeps the larger value; a source of value 0 holds nothing.
        r, decay_dt, absorbing, substeps: as in :func:`diffuse`.
        settle: skip the rest of a field's substeps once the first leaves it bit for bit
            unchanged (a settled field: every further substep would too). The fields are the
            same either way; off only to show that (tested) and to time it (``crestrl bench``).

    Returns:
        How many of the jobs were settled.
    """
    threads = numba.get_num_threads()
    chunks = 1 if threads == 1 else threads * _CHUNKS_PER_THREAD
    with numba.parallel_chunksize(1):
        return _diffuse_sources_nb(
            shared,
            leaders,
            own,
            tables,
            jobs,
            np.ascontiguousarray(
                np.broadcast_to(np.asarray(values, np.float64), tables.shape[1:2])
            ),
            r,
            decay_dt,
            absorbing,
            substeps,
            chunks,
            settle,
        )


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
def gradient_point(C: Array, x: float, y: float, h: float, absorbing: bool) -> tuple[float, float]:
    """``(dC/dx, dC/dy)`` at point ``(x, y)``, bilinear in the nodal gradients."""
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
def gradient_at(C: Array, points: Array, spacing: float, absorbing: bool) -> Array:
    """Compiled :func:`crestrl.fields.gradient.gradient_at_reference`.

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
        out[m, 0], out[m, 1] = gradient_point(C, points[m, 0], points[m, 1], spacing, absorbing)
    return out


@njit(cache=True, fastmath=False)
def gradient_at_each(fields: Array, points: Array, spacing: float, absorbing: bool) -> Array:
    """Compiled :func:`~crestrl.fields.gradient.gradient_at_each_reference`: field ``f`` at ``f``.

    Args:
        fields: ``(F, n, n)`` fields.
        points: ``(F, 2)`` float64 points.
        spacing, absorbing: as in :func:`gradient_at`.

    Returns:
        ``(F, 2)`` float64 array.
    """
    F = fields.shape[0]
    if points.shape[0] != F:
        raise ValueError("gradient_at_each: need one point per field")
    out = np.empty((F, 2), dtype=np.float64)
    for f in range(F):
        out[f, 0], out[f, 1] = gradient_point(
            fields[f], points[f, 0], points[f, 1], spacing, absorbing
        )
    return out
