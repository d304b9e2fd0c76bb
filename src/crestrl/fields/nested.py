"""Cheap C3a fields for training: a coarse far field and a fine window (readable NumPy reference).

The paper's C3a of one sensing cell is eq. 9 on the 101 x 101 grid with every *other* cell's disk
held at C0 (:func:`crestrl.fields.diffusion.diffuse_reference`), 100 substeps per particle step.
Two declared approximations (config ``c3a.scheme``, docs/model/cheap-fields.md 2.18) do less work:

``"coarse"``
    the field on a coarser grid (``c3a.coarse_spacing``, e.g. 0.2: 51 x 51 nodes) with fewer,
    longer substeps (``c3a.coarse_substeps``). A disk covers only a few coarse nodes, so each
    node is held in proportion to the area of its control square ``[x +- h/2] x [y +- h/2]``
    that the disk covers (:func:`coverage_weights`, estimated on ``COVER_SAMPLES^2`` points):
    ``C <- C + w (C0 - C)`` before the first and after every substep (``w = 1`` is a held node).

``"window"``
    the coarse far field plus a window of the paper's grid, ``2 w + 1`` nodes a side
    (``c3a.window_half_width`` = w), centred on the node nearest the sensing cell and shifted
    to stay inside the box. Inside the window eq. 9 runs with ``c3a.window_substeps`` substeps
    and the other cells' disks held exactly (the nodes of :meth:`Grid.disk_nodes`); its ring of
    edge nodes on sides that are not box walls is held at the coarse field, interpolated
    bilinearly and linearly in time between the start and the end of the particle step; sides
    on a box wall keep the wall condition of eq. 9. The window persists from step to step; when
    it moves, the nodes it gains are filled from the coarse field. A cell senses the gradient of
    its window (of its coarse field without one).

Per step and sensing field the order is: new window origin; edge values ``e0`` and the nodes
the window gains from the coarse field at the step's start; the coarse substeps; edge values
``e1``; the window substeps. The compiled twins in :mod:`crestrl.fields.nested_kernels` follow
this order and agree with these functions to rounding.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import numpy.typing as npt

from crestrl.fields.diffusion import check_boundary, ftcs_step_reference
from crestrl.fields.gradient import gradient_at_reference, interpolate
from crestrl.fields.grid import Grid

__all__ = [
    "COVER_SAMPLES",
    "coarse_step_reference",
    "coverage_holds",
    "coverage_weights",
    "diffuse_partial_reference",
    "nested_gradient_reference",
    "nested_step_reference",
    "window_edges",
    "window_origin",
]

#: Sample points per axis of a coarse node's control square for its covered fraction.
COVER_SAMPLES = 4

Array = npt.NDArray[Any]


def coverage_weights(
    grid: Grid, centers: npt.ArrayLike, radius: float
) -> tuple[npt.NDArray[np.int64], npt.NDArray[np.float64]]:
    """Held nodes and weights of disk sources on ``grid``: the covered fraction of each node.

    A node's weight is the fraction of the ``COVER_SAMPLES^2`` points
    ``x + h ((k + 1/2) / S - 1/2)`` (same in y) of its control square that lie within ``radius``
    of a centre, the largest over the sources. Returns ``(nodes, weights)``: sorted flat
    indices ``iy * n + ix`` and weights in ``(0, 1]``.
    """
    nodes, weights, _ = coverage_holds(grid, centers, radius, 1.0)
    return nodes, weights


def coverage_holds(
    grid: Grid, centers: npt.ArrayLike, radius: float, values: float | npt.ArrayLike
) -> tuple[npt.NDArray[np.int64], npt.NDArray[np.float64], npt.NDArray[np.float64]]:
    """:func:`coverage_weights` for sources of values ``values`` (one, or one per centre):
    ``(nodes, weights, node_values)``. Each node is held by the source with the largest
    covered fraction times value (the largest fraction when the values are equal); a source of
    value 0 or less holds nothing."""
    pts = np.asarray(centers, dtype=np.float64).reshape(-1, 2)
    vals = np.broadcast_to(np.asarray(values, dtype=np.float64), pts.shape[:1])
    n, h = grid.n, float(grid.spacing)
    s = COVER_SAMPLES
    offsets = h * ((np.arange(s) + 0.5) / s - 0.5)
    best = np.zeros(n * n)  # weight times value of the holding source
    weight, value = np.zeros(n * n), np.zeros(n * n)
    for (cx, cy), v in zip(pts, vals, strict=True):
        if v <= 0:
            continue
        reach = radius + h / 2
        ix = np.arange(
            max(0, math.ceil((cx - reach) / h)), min(n - 1, math.floor((cx + reach) / h)) + 1
        )
        iy = np.arange(
            max(0, math.ceil((cy - reach) / h)), min(n - 1, math.floor((cy + reach) / h)) + 1
        )
        for j in iy:
            for i in ix:
                dx = i * h + offsets - cx
                dy = j * h + offsets - cy
                inside = dy[:, None] ** 2 + dx[None, :] ** 2 <= radius * radius
                w = inside.sum() / (s * s)
                k = j * n + i
                if w * v > best[k]:
                    best[k], weight[k], value[k] = w * v, w, v
    nodes = np.flatnonzero(best > 0)
    return nodes.astype(np.int64), weight[nodes], value[nodes]


def diffuse_partial_reference(
    C: Array,
    nodes: npt.ArrayLike,
    weights: npt.ArrayLike,
    value: float | npt.ArrayLike,
    r: float,
    decay_dt: float,
    boundary: str,
    substeps: int,
) -> Array:
    """``substeps`` FTCS substeps of eq. 9 with nodes held in part: ``C <- C + w (value - C)``
    before the first and after every substep (``w = 1`` holds a node at ``value``; ``value``
    is one for all nodes or one per node)."""
    check_boundary(boundary)
    idx = np.asarray(nodes, dtype=np.int64).reshape(-1)
    w = np.asarray(weights, dtype=C.dtype).reshape(-1)
    out = np.array(C, copy=True)
    val = np.broadcast_to(np.asarray(value, dtype=out.dtype), idx.shape)

    def hold(field: Array) -> None:
        flat = field.reshape(-1)
        flat[idx] = flat[idx] + w * (val - flat[idx])

    hold(out)
    for _ in range(int(substeps)):
        out = ftcs_step_reference(out, r, decay_dt, boundary)
        hold(out)
    return out


def window_origin(n: int, half_width: int, point: npt.ArrayLike, spacing: float) -> tuple[int, int]:
    """``(oy, ox)``: the lower-left node of the window of ``2 w + 1`` nodes around ``point``.

    The window is centred on the node nearest the point (``floor(x / h + 1/2)``) and shifted to
    stay inside the ``n x n`` grid.
    """
    size = 2 * half_width + 1
    x, y = (float(v) for v in np.asarray(point, dtype=np.float64).reshape(2))
    ox = min(max(math.floor(x / spacing + 0.5) - half_width, 0), n - size)
    oy = min(max(math.floor(y / spacing + 0.5) - half_width, 0), n - size)
    return oy, ox


def window_edges(n: int, size: int, origin: tuple[int, int]) -> npt.NDArray[np.int64]:
    """Local flat indices ``iy * size + ix`` of the window's edge nodes held at the coarse field:
    the ring nodes on sides that are not box walls; bottom row, top row, left and right
    columns, in that order."""
    oy, ox = origin
    last = size - 1
    left, right = ox > 0, ox + last < n - 1
    below, above = oy > 0, oy + last < n - 1

    def held(iy: int, ix: int) -> bool:
        return (
            (ix == 0 and left)
            or (ix == last and right)
            or (iy == 0 and below)
            or (iy == last and above)
        )

    ring = [(0, ix) for ix in range(size)] + [(last, ix) for ix in range(size)]
    ring += [(iy, 0) for iy in range(1, last)] + [(iy, last) for iy in range(1, last)]
    return np.array([iy * size + ix for iy, ix in ring if held(iy, ix)], dtype=np.int64)


def _node_points(size: int, origin: tuple[int, int], spacing: float) -> Array:
    """Coordinates ``(x, y)`` of the window's nodes in local flat order, ``(size^2, 2)``."""
    oy, ox = origin
    iy, ix = np.divmod(np.arange(size * size), size)
    return np.stack([(ox + ix) * spacing, (oy + iy) * spacing], axis=1)


def coarse_step_reference(
    coarse: Array,
    sources: npt.ArrayLike,
    *,
    coarse_grid: Grid,
    radius: float,
    value: float | npt.ArrayLike,
    r: float,
    decay_dt: float,
    boundary: str,
    substeps: int,
) -> Array:
    """One particle step of the coarse field held in part at the disks of ``sources`` (S, 2),
    each at ``value`` (one for all, or one per source; see :func:`coverage_holds`)."""
    nodes, weights, vals = coverage_holds(coarse_grid, sources, radius, value)
    return diffuse_partial_reference(coarse, nodes, weights, vals, r, decay_dt, boundary, substeps)


def nested_step_reference(
    coarse: Array,
    window: Array,
    origin: tuple[int, int],
    point: npt.ArrayLike,
    sources: npt.ArrayLike,
    *,
    grid: Grid,
    coarse_grid: Grid,
    radius: float,
    value: float | npt.ArrayLike,
    r_coarse: float,
    decay_coarse: float,
    r_window: float,
    decay_window: float,
    boundary: str,
    coarse_substeps: int,
    window_substeps: int,
) -> tuple[Array, Array, tuple[int, int]]:
    """One particle step of the field a cell at ``point`` senses (see the module docstring).

    Args:
        coarse: ``(nc, nc)`` coarse field on ``coarse_grid``.
        window: ``(2 w + 1, 2 w + 1)`` window of ``grid`` nodes, lower-left node ``origin``;
            ``origin = (-1, -1)`` means no window yet (it is filled from the coarse field).
        point: the sensing cell's centre at the end of the step.
        sources: ``(S, 2)`` centres of the disks held in this field (the other cells).
        value: the value the disks hold, one for all or one per source (0: holds nothing);
            a window node two disks share keeps the larger value.
        r_coarse, decay_coarse: ``D dt / h^2`` and ``k dt`` of a coarse substep.
        r_window, decay_window: the same for a window substep.

    Returns:
        The new coarse field, window and origin.
    """
    size = window.shape[0]
    n, h, hc = grid.n, float(grid.spacing), float(coarse_grid.spacing)
    new_origin = window_origin(n, (size - 1) // 2, point, h)
    pts = _node_points(size, new_origin, h)
    from_coarse = interpolate(coarse, pts, hc).reshape(size, size).astype(window.dtype)
    if origin[0] < 0:
        win = from_coarse
    else:
        win = from_coarse.copy()
        dy, dx = new_origin[0] - origin[0], new_origin[1] - origin[1]
        for iy in range(size):
            for ix in range(size):
                jy, jx = iy + dy, ix + dx
                if 0 <= jy < size and 0 <= jx < size:
                    win[iy, ix] = window[jy, jx]
    edges = window_edges(n, size, new_origin)
    e0 = interpolate(coarse, pts[edges], hc)
    coarse = coarse_step_reference(
        coarse,
        sources,
        coarse_grid=coarse_grid,
        radius=radius,
        value=value,
        r=r_coarse,
        decay_dt=decay_coarse,
        boundary=boundary,
        substeps=coarse_substeps,
    )
    e1 = interpolate(coarse, pts[edges], hc)
    # The other cells' disk nodes that fall inside the window, in local flat indices, each
    # at the largest value of the disks that cover it.
    oy, ox = new_origin
    centres = np.asarray(sources, dtype=np.float64).reshape(-1, 2)
    best: dict[int, float] = {}
    values = np.broadcast_to(np.asarray(value, dtype=np.float64), centres.shape[:1])
    for c, v in zip(centres, values, strict=True):
        if v <= 0:
            continue
        rows, cols = np.divmod(grid.disk_nodes(c, radius), n)
        ok = (rows >= oy) & (rows < oy + size) & (cols >= ox) & (cols < ox + size)
        for q in ((rows[ok] - oy) * size + (cols[ok] - ox)).tolist():
            best[q] = max(best.get(q, v), v)
    held_nodes = np.array(sorted(best), dtype=np.int64)
    val = np.array([best[q] for q in held_nodes.tolist()], dtype=win.dtype)
    flat = win.reshape(-1)
    flat[edges] = e0
    flat[held_nodes] = val
    for k in range(window_substeps):
        # Absorbing walls zero every side of the window here; the sides that are not box
        # walls are held at the coarse field next.
        win = ftcs_step_reference(win, r_window, decay_window, boundary)
        s = (k + 1) / window_substeps
        flat = win.reshape(-1)
        flat[edges] = e0 + s * (e1 - e0)
        flat[held_nodes] = val
    return coarse, win, new_origin


def nested_gradient_reference(
    coarse: Array,
    window: Array | None,
    origin: tuple[int, int],
    point: npt.ArrayLike,
    *,
    grid: Grid,
    coarse_grid: Grid,
    boundary: str,
) -> npt.NDArray[np.float64]:
    """The C3a gradient a cell at ``point`` senses, ``(2,)``: from its window (in window
    coordinates, its sides treated as walls, which the gradient at the centre never reaches)
    or, without a window (``window`` None or empty, ``origin`` negative), from the coarse field."""
    pt = np.asarray(point, dtype=np.float64).reshape(1, 2)
    if window is None or window.size == 0 or origin[0] < 0:
        return gradient_at_reference(coarse, pt, coarse_grid.spacing, boundary)[0]
    h = float(grid.spacing)
    local = pt - np.array([[origin[1] * h, origin[0] * h]])
    return gradient_at_reference(window, local, h, boundary)[0]
