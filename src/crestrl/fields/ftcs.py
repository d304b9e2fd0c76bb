"""Building blocks of the compiled FTCS kernels (eq. 9), shared by their siblings.

:mod:`crestrl.fields.kernels` (diffusion with fixed holds) and
:mod:`crestrl.fields.nested_kernels` (partial holds, moving windows) build their sweeps from
these: the padded scratch layout and its two buffers, held nodes, the mirror ghost refill,
the stencil, absorbing walls, the copies in and out of the scratch, and the disk of nodes a
source holds. :mod:`crestrl.fields.kernels` explains why the layout is what it is.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import numpy.typing as npt
from numba import njit

from crestrl.numerics import contract_flags

__all__ = [
    "ALIGN",
    "FASTMATH",
    "TOL",
    "absorb",
    "buffers",
    "disk_row",
    "disk_width",
    "fill_ghosts",
    "held_nodes",
    "hold",
    "layout",
    "load",
    "settled",
    "stencil",
    "store",
]

Array = npt.NDArray[Any]

#: numba's fastmath flags of the FTCS kernels: FMA contraction only, as every other flag
#: could change results beyond rounding or break NaN handling; none in portable mode
#: (:func:`crestrl.numerics.contract_flags`).
FASTMATH = contract_flags()
#: Bytes each scratch row is aligned to (one AVX2 register).
ALIGN = 32
#: Tolerance of a node on a source disk's edge, as :meth:`crestrl.fields.grid.Grid.disk_nodes`.
TOL = 1e-9


@njit(cache=True)
def layout(ny: int, nx: int, itemsize: int) -> tuple[int, int, int, int]:
    """Padded scratch layout of an ``(ny, nx)`` field: ``(p, lo, span, need)``.

    ``p`` is the padded row length (a multiple of 32 bytes, at least ``nx + 2``); node
    ``(iy, ix)`` lives at ``lo + iy * p + ix`` of a buffer (so ghost columns at ``ix = -1`` and
    ``nx``, ghost rows at ``iy = -1`` and ``ny``); ``span`` is the length of one buffer and the
    distance from the first buffer to the second; ``need`` is the scratch length for both,
    including the slack used to align the first one.
    """
    lane = ALIGN // itemsize
    p = ((nx + 2 + lane - 1) // lane) * lane
    # A margin of one lane, the ghost row, the ny rows, the ghost row, a margin.
    size = (ny + 2) * p + 2 * lane
    lo = lane + p + 1
    # Choose the distance between the buffers so that the loop's store address and each of
    # its five load addresses differ by at least 256 bytes modulo 4 KiB (or as much as any
    # distance allows): loads that match an earlier store in the low 12 address bits wait
    # for it ("4K aliasing").
    span = size
    best = -1
    for k in range(4096 // ALIGN):
        dist = size + k * lane
        worst = 4096
        for d in (-p, -1, 0, 1, p):
            x = ((dist + d) * itemsize) % 4096
            worst = min(worst, x, 4096 - x)
        if worst > best:
            best = worst
            span = dist
        if worst >= 256:
            break
    return p, lo, span, span + size + lane


@njit(cache=True)
def buffers(scratch: Array, span: int, size: int) -> tuple[Array, Array]:
    """The two aligned buffers ``A`` and ``B`` of length ``size`` inside ``scratch``."""
    off = ((-scratch.ctypes.data) % ALIGN) // scratch.itemsize  # < one lane
    return scratch[off : off + size], scratch[off + span : off + span + size]


@njit(cache=True)
def held_nodes(held: Array, ny: int, nx: int, p: int, lo: int, out: Array) -> int:
    """Write the valid entries of ``held`` as scratch indices into ``out``; return the count.

    Entries outside ``[0, ny * nx)`` (the ``-1`` padding) are dropped. ``out`` is uint64 so
    that stores through it need no negative-index check.
    """
    size = ny * nx
    m = 0
    for j in range(held.shape[0]):
        h = held[j]
        if 0 <= h < size:
            out[m] = lo + (h // nx) * p + h % nx
            m += 1
    return m


@njit(cache=True, inline="always")
def hold(buf: Array, nodes: Array, values: Array, count: int) -> None:
    """Hold ``nodes[j]`` at ``values[j]``; a node listed twice keeps its last value."""
    for j in range(count):
        buf[nodes[j]] = values[j]


@njit(cache=True, inline="always")
def fill_ghosts(s: Array, ny: int, nx: int, p: int, lo: int) -> None:
    """Mirror ghosts of buffer ``s``: ``C_{-1} = C_1`` and ``C_n = C_{n-2}`` on every side.

    The ghost columns are written from the top row down, so that the rows the next sweep
    reads first (it starts at the bottom) hold the oldest stores: a vector load that overlaps
    a scalar store still in the store buffer waits for it. Unsigned indices spare the
    negative-index checks.
    """
    west = np.uint64(lo - 1)  # west ghost of row 0; its node ix = 1 is two further on
    east = np.uint64(lo + nx)  # east ghost of row 0; its node ix = nx - 2 is two back
    two = np.uint64(2)
    for j in range(ny):
        q = np.uint64(ny - 1 - j) * np.uint64(p)
        s[west + q] = s[west + q + two]
        s[east + q] = s[east + q - two]
    # Ghost rows, ghost columns included (corners are mirrored both ways).
    below = s[lo - p - 1 :]  # ghost row -1; row 1 is 2 p further on
    for c in range(nx + 2):
        below[c] = below[2 * p + c]
    above = s[lo + (ny - 2) * p - 1 :]  # row ny - 2; the ghost row ny is 2 p further on
    for c in range(nx + 2):
        above[2 * p + c] = above[c]


@njit(cache=True, fastmath=FASTMATH, inline="always")
def stencil(src: Array, dst: Array, ny: int, p: int, lo: int, r: Any, a: Any) -> None:
    """Eq. 9 for rows ``0 .. ny-1`` of ``src`` into ``dst``, as one flat loop.

    The loop starts at the (aligned) west ghost of row 0 and runs over whole padded rows; the
    ghost and padding columns receive meaningless values that no node reads before the next
    ghost refill.
    """
    m = ny * p
    south = src[lo - 1 - p :]
    mid = src[lo - 2 :]
    north = src[lo - 1 + p :]
    out = dst[lo - 1 :]
    for j in range(m):
        out[j] = a * mid[j + 1] + r * ((mid[j] + mid[j + 2]) + (south[j] + north[j]))


@njit(cache=True, inline="always")
def absorb(d: Array, ny: int, nx: int, p: int, lo: int, zero: Any) -> None:
    """Absorbing walls: zero the wall nodes of buffer ``d``."""
    rows = d[lo:]
    for ix in range(nx):
        rows[ix] = zero
        rows[(ny - 1) * p + ix] = zero
    east = d[lo + nx - 1 :]
    for q in range(0, ny * p, p):
        rows[q] = zero
        east[q] = zero


@njit(cache=True, inline="always")
def load(C: Array, A: Array, B: Array, p: int, lo: int, zero: Any) -> None:
    """Copy field ``C`` into buffer ``A`` of the padded layout and clear what the sweep reads.

    Values that no node depends on still go through the loop: keep them finite and normal.
    The sweep writes whole padded rows 0 .. ny-1 of its output, so only what it reads and
    nothing writes is cleared: both ghost rows with their padding (the ghost refill writes
    only their columns -1 .. nx) and A's padding columns; the margins are never read.
    """
    ny, nx = C.shape
    g = lo - 1 - p  # ghost row -1, from its (aligned) ghost column
    top = g + (ny + 1) * p  # ghost row ny
    for c in range(p):
        A[g + c] = zero
        B[g + c] = zero
        A[top + c] = zero
        B[top + c] = zero
    flat = C.reshape(ny * nx)
    for iy in range(ny):
        row = flat[iy * nx : iy * nx + nx]
        dst = A[lo + iy * p : lo + iy * p + p - 1]  # the row's nodes and its padding
        for ix in range(nx):
            dst[ix] = row[ix]
        for ix in range(nx, p - 1):
            dst[ix] = zero


@njit(cache=True)
def settled(before: Array, after: Array, ny: int, nx: int, p: int, lo: int) -> bool:
    """Whether buffers ``before`` and ``after`` hold the same bits at every node.

    Then a substep (with the same held nodes) maps the field to itself, and so does every
    further one: the rest of a call's substeps would store these very bits. Equal values of
    another sign of zero count as different, and NaN is never equal, so the answer is exact.
    """
    a_all = before[lo:]
    b_all = after[lo:]
    for iy in range(ny):
        a = a_all[iy * p : iy * p + nx]
        b = b_all[iy * p : iy * p + nx]
        for ix in range(nx):
            x = a[ix]
            y = b[ix]
            if x != y:
                return False
            if x == 0 and math.copysign(1.0, x) != math.copysign(1.0, y):
                return False
    return True


@njit(cache=True, inline="always")
def store(C: Array, newest: Array, p: int, lo: int) -> None:
    """Copy the nodes of buffer ``newest`` (padded layout) back into field ``C``."""
    ny, nx = C.shape
    flat = C.reshape(ny * nx)
    src_all = newest[lo:]
    for iy in range(ny):
        row = flat[iy * nx : iy * nx + nx]
        src = src_all[iy * p : iy * p + nx]
        for ix in range(nx):
            row[ix] = src[ix]


@njit(cache=True)
def disk_row(cx: float, cy: float, radius: float, n: int, h: float, out: Array) -> int:
    """Flat indices of the nodes within ``radius`` of ``(cx, cy)``, as ``Grid.disk_nodes``."""
    reach = radius + TOL
    ix0 = max(0, math.ceil((cx - reach) / h - TOL))
    ix1 = min(n - 1, math.floor((cx + reach) / h + TOL))
    iy0 = max(0, math.ceil((cy - reach) / h - TOL))
    iy1 = min(n - 1, math.floor((cy + reach) / h + TOL))
    m = 0
    for iy in range(iy0, iy1 + 1):
        dy = iy * h - cy
        for ix in range(ix0, ix1 + 1):
            dx = ix * h - cx
            if dy * dy + dx * dx <= reach * reach and m < out.shape[0]:
                out[m] = iy * n + ix
                m += 1
    for j in range(m, out.shape[0]):
        out[j] = -1
    return m


@njit(cache=True)
def disk_width(radius: float, h: float) -> int:
    """At most how many nodes of a grid of spacing ``h`` a disk of ``radius`` holds."""
    return (int(2.0 * radius / h) + 3) ** 2
