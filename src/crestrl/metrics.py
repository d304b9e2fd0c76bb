"""Collective-migration metrics: pure functions over trajectories (docs/model/collective.md 2.13).

Every function takes either a :class:`~crestrl.io.trajectory.Trajectory` or plain arrays and
returns NumPy arrays or numbers; nothing is drawn, written or cached. Shapes: ``T`` frames,
``N`` particles (NC cells first, then placodes, as in a trajectory file), ``N_nc`` NC cells.

Which cells a metric sees
-------------------------
- Only NC cells (leaders and followers); placodes are fixed targets and never counted.
  ``select`` narrows this to some kinds, e.g. ``select=FOLLOWER`` for followers only.
- Cohesion (:func:`mean_nearest_neighbour_distance`, :func:`cluster_count`,
  :func:`radius_of_gyration`) uses the cells *in the box* in a frame: state ``MOVING`` or
  ``ARRIVED`` (an arrived cell that stays, rules 'stay' and 'chain'), not ``REMOVED``.
- The order parameter uses the ``MOVING`` cells only: arrived cells are frozen by the world.
- ``REMOVED`` in crestrl files always means "removed on arrival" (rule 'remove'), so arrival
  is the first frame in which a cell is no longer ``MOVING``.

With plain arrays, ``states`` defaults to every particle ``MOVING`` and ``kinds`` to every
particle a leader (no placodes), which is what hand-made examples usually want.

Frames without enough cells give NaN for averages (``0`` for :func:`cluster_count`);
:func:`window_mean` skips NaN frames, and :func:`summarize` reports NaN as ``None`` so that its
result can be written as JSON.

This module depends only on NumPy, SciPy, :mod:`crestrl.kinds` and the trajectory type.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from typing import Literal

import numpy as np
import numpy.typing as npt
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from crestrl.io.trajectory import Trajectory
from crestrl.kinds import FOLLOWER, LEADER, MOVING, PLACODE, REMOVED

__all__ = [
    "ProgressReference",
    "Select",
    "arrival_steps",
    "cell_progress",
    "cluster_count",
    "first_arrival_step",
    "group_arrival_step",
    "leader_front_index",
    "mean_nearest_neighbour_distance",
    "order_parameter",
    "radius_of_gyration",
    "summarize",
    "terminal_speed",
    "window_mean",
]

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]
BoolArray = npt.NDArray[np.bool_]

#: Kinds of NC cells a metric uses: ``None`` for all NC cells, one kind (``LEADER`` or
#: ``FOLLOWER``) or several.
Select = int | Iterable[int] | None

#: What "progress toward the placodes" measures, see :func:`cell_progress`.
ProgressReference = Literal["nearest_placode", "row"]

# Frames per block in the pairwise computations: bounds memory to about
# _CHUNK * N^2 * 3 * 8 bytes (30 MB for N = 100) whatever the trajectory length.
_CHUNK = 128


# ------------------------------------------------------------------ argument handling


def _kinds_or_default(kinds: npt.ArrayLike | None, n: int) -> npt.NDArray[np.int8]:
    if kinds is None:
        return np.full(n, LEADER, dtype=np.int8)
    k = np.asarray(kinds)
    if k.shape != (n,):
        raise ValueError(f"kinds has shape {k.shape}, expected (N,) = ({n},)")
    return k.astype(np.int8, copy=False)


def _states_or_default(
    states: npt.ArrayLike | None, shape: tuple[int, int]
) -> npt.NDArray[np.int8]:
    if states is None:
        return np.full(shape, MOVING, dtype=np.int8)
    s = np.asarray(states)
    if s.shape != shape:
        raise ValueError(f"states has shape {s.shape}, expected (T, N) = {shape}")
    return s.astype(np.int8, copy=False)


def _frames(
    data: Trajectory | npt.ArrayLike,
    states: npt.ArrayLike | None,
    kinds: npt.ArrayLike | None,
    *,
    what: str,
) -> tuple[FloatArray, npt.NDArray[np.int8], npt.NDArray[np.int8]]:
    """``(values (T, N, 2), states (T, N), kinds (N,))`` from a trajectory or plain arrays.

    ``what`` is the trajectory attribute to use (``"positions"`` or ``"velocities"``).
    """
    if isinstance(data, Trajectory):
        if states is not None or kinds is not None:
            raise ValueError("pass either a Trajectory or arrays with states/kinds, not both")
        return getattr(data, what), data.states, data.kinds
    values = np.asarray(data, dtype=np.float64)
    if values.ndim != 3 or values.shape[2] != 2:
        raise ValueError(f"{what} has shape {values.shape}, expected (T, N, 2)")
    t, n = values.shape[:2]
    return values, _states_or_default(states, (t, n)), _kinds_or_default(kinds, n)


def _selected(kinds: npt.NDArray[np.int8], select: Select) -> BoolArray:
    """``(N,)``: the NC cells of the selected kinds."""
    if select is None:
        chosen = {LEADER, FOLLOWER}
    elif isinstance(select, int | np.integer):
        chosen = {int(select)}
    else:
        chosen = {int(s) for s in select}
    if PLACODE in chosen or not chosen <= {LEADER, FOLLOWER}:
        raise ValueError(
            f"select must name NC cell kinds (LEADER = {LEADER}, FOLLOWER = {FOLLOWER}), "
            f"got {sorted(chosen)}"
        )
    return np.isin(kinds, sorted(chosen))


def _in_box(states: npt.NDArray[np.int8], kinds: npt.NDArray[np.int8], select: Select) -> BoolArray:
    """``(T, N)``: selected NC cells that are still in the box (not ``REMOVED``)."""
    return (states != REMOVED) & _selected(kinds, select)[None, :]


def _diameters(diameters: float | npt.ArrayLike, n: int) -> FloatArray:
    d = np.broadcast_to(np.asarray(diameters, dtype=np.float64), (n,))
    if not np.all(np.isfinite(d) & (d > 0)):
        raise ValueError("diameters must be positive and finite")
    return d


def _pair_distances(pos: FloatArray) -> FloatArray:
    """``(t, N, N)`` centre distances of a block of frames ``(t, N, 2)``."""
    diff = pos[:, :, None, :] - pos[:, None, :, :]
    return np.sqrt(np.einsum("tijk,tijk->tij", diff, diff))


def _safe_ratio(num: FloatArray, den: npt.NDArray[np.int64] | FloatArray) -> FloatArray:
    """``num / den`` with NaN where ``den == 0`` (and no floating-point warning)."""
    den = np.asarray(den, dtype=np.float64)
    out = np.full(num.shape, np.nan)
    np.divide(num, den, out=out, where=den > 0)
    return out


# ------------------------------------------------------------------ arrival


def arrival_steps(
    data: Trajectory | npt.ArrayLike,
    kinds: npt.ArrayLike | None = None,
    steps: npt.ArrayLike | None = None,
) -> IntArray:
    """Step at which each NC cell arrived, ``-1`` if it never did; shape ``(N_nc,)`` int64.

    A cell arrives in the first frame ``t`` whose state is ``ARRIVED`` or ``REMOVED`` (removal
    only happens on arrival); the result is ``steps[t]``. For a trajectory written by
    :func:`crestrl.experiments.simulate` this equals ``World.arrival_step`` and the
    ``arrival_steps`` of the episode.

    Parameters
    ----------
    data
        A trajectory, or its ``states`` ``(T, N)``.
    kinds
        ``(N,)`` particle kinds, only with plain ``states`` (default: all NC cells).
    steps
        ``(T,)`` step of each frame, only with plain ``states`` (default ``0 .. T-1``).

    Returns
    -------
    ``(N_nc,)`` int64, in the order of the NC cells (leaders, then followers).
    """
    if isinstance(data, Trajectory):
        if kinds is not None or steps is not None:
            raise ValueError("pass either a Trajectory or states with kinds/steps, not both")
        states, k, st = data.states, data.kinds, data.steps
    else:
        states = np.asarray(data)
        if states.ndim != 2:
            raise ValueError(f"states has shape {states.shape}, expected (T, N)")
        k = _kinds_or_default(kinds, states.shape[1])
        st = np.arange(states.shape[0]) if steps is None else np.asarray(steps)
        if st.shape != (states.shape[0],):
            raise ValueError(f"steps has shape {st.shape}, expected (T,) = ({states.shape[0]},)")
    done = states[:, k != PLACODE] != MOVING  # (T, N_nc)
    first = np.argmax(done, axis=0)  # 0 where never done; told apart by done.any
    return np.where(done.any(axis=0), np.asarray(st, dtype=np.int64)[first], -1).astype(np.int64)


def _arrival_array(
    arrival: Trajectory | Sequence[int | None] | npt.ArrayLike,
    kinds: npt.ArrayLike | None,
    select: Select,
) -> IntArray:
    """Per-cell arrival steps as int64 with -1 for never, restricted to ``select``."""
    if isinstance(arrival, Trajectory):
        if kinds is not None:
            raise ValueError("kinds comes from the trajectory; do not pass it")
        steps = arrival_steps(arrival)
        k = arrival.kinds[arrival.kinds != PLACODE]
    else:
        raw = list(np.asarray(arrival, dtype=object).ravel())
        steps = np.array([-1 if s is None or s < 0 else int(s) for s in raw], dtype=np.int64)
        k = _kinds_or_default(kinds, steps.shape[0])
    return steps[_selected(k, select)]


def group_arrival_step(
    arrival: Trajectory | Sequence[int | None] | npt.ArrayLike,
    fraction: float,
    *,
    kinds: npt.ArrayLike | None = None,
    select: Select = None,
) -> int | None:
    """Steps until ``fraction`` of the NC cells have arrived, ``None`` if that never happened.

    With ``n`` cells, the answer is the arrival step of the ``k``-th cell to arrive, where
    ``k = ceil(fraction * n)`` (at least 1): 50 % of 10 cells is the 5th arrival, 90 % the 9th.

    Parameters
    ----------
    arrival
        A trajectory, or the per-cell arrival steps ``(N_nc,)`` as from :func:`arrival_steps`
        or ``EpisodeResult.arrival_steps`` (``None`` or a negative value: never arrived).
    fraction
        In ``(0, 1]``, e.g. 0.5 and 0.9.
    kinds
        ``(N_nc,)`` kinds of the cells of a plain ``arrival`` list (needed for ``select``).
    select
        Count only these kinds (default: all NC cells).
    """
    if not 0.0 < fraction <= 1.0:
        raise ValueError(f"fraction must be in (0, 1], got {fraction}")
    steps = _arrival_array(arrival, kinds, select)
    n = steps.shape[0]
    if n == 0:
        return None
    # The tolerance keeps float products such as 0.7 * 10 = 7.000000000000001 from asking
    # for one cell more than meant.
    k = max(1, math.ceil(fraction * n - 1e-9))
    arrived = np.sort(steps[steps >= 0])
    return int(arrived[k - 1]) if arrived.shape[0] >= k else None


def first_arrival_step(
    arrival: Trajectory | Sequence[int | None] | npt.ArrayLike,
    *,
    kinds: npt.ArrayLike | None = None,
    select: Select = None,
) -> int | None:
    """Step of the earliest arrival of any (selected) NC cell, ``None`` if none arrived."""
    steps = _arrival_array(arrival, kinds, select)
    arrived = steps[steps >= 0]
    return int(arrived.min()) if arrived.size else None


# ------------------------------------------------------------------ cohesion


def mean_nearest_neighbour_distance(
    data: Trajectory | npt.ArrayLike,
    states: npt.ArrayLike | None = None,
    kinds: npt.ArrayLike | None = None,
    *,
    select: Select = None,
) -> FloatArray:
    """Mean nearest-neighbour centre distance per frame, ``(T,)`` float64.

    In frame ``t``, over the set ``S_t`` of selected NC cells in the box (not ``REMOVED``):
    ``mean_{i in S_t} min_{j in S_t, j != i} |r_i - r_j|``. Neighbours are searched in ``S_t``
    only, so ``select=FOLLOWER`` measures how close followers are to other followers. NaN where
    ``|S_t| < 2``.

    Parameters
    ----------
    data
        A trajectory, or positions ``(T, N, 2)``.
    states, kinds
        ``(T, N)`` and ``(N,)``, only with plain positions (defaults: see the module docstring).
    select
        NC cell kinds to include (default all).
    """
    pos, st, k = _frames(data, states, kinds, what="positions")
    mask = _in_box(st, k, select)
    out = np.empty(pos.shape[0])
    for a in range(0, pos.shape[0], _CHUNK):
        m = mask[a : a + _CHUNK]
        d = _pair_distances(pos[a : a + _CHUNK])
        pair = m[:, :, None] & m[:, None, :]
        pair &= ~np.eye(pos.shape[1], dtype=bool)[None]
        nn = np.where(pair, d, np.inf).min(axis=2)  # (t, N); inf for cells without neighbours
        n = m.sum(axis=1)
        ok = m & (n >= 2)[:, None]
        out[a : a + _CHUNK] = _safe_ratio(np.where(ok, nn, 0.0).sum(axis=1), np.where(n >= 2, n, 0))
    return out


def cluster_count(
    data: Trajectory | npt.ArrayLike,
    states: npt.ArrayLike | None = None,
    kinds: npt.ArrayLike | None = None,
    diameters: float | npt.ArrayLike | None = None,
    *,
    contact_factor: float = 1.0,
    select: Select = None,
) -> IntArray:
    """Number of clusters of the contact graph per frame, ``(T,)`` int64.

    Nodes are the selected NC cells in the box (not ``REMOVED``); cells ``i`` and ``j`` are in
    contact when ``|r_i - r_j| < contact_factor * (d_i + d_j) / 2``. A cluster is a connected
    component, so a lone cell is a cluster of one and a chain of touching cells is one cluster.
    Placodes are not nodes: two cells that each touch a placode but not each other are two
    clusters. 0 where no cell is in the box.

    ``contact_factor = 1`` counts exactly the pairs the repulsion of eq. 2 acts on (it acts
    only while centres are closer than a diameter); a value slightly above 1 (e.g. 1.1) also
    joins cells that are side by side but momentarily not pushing each other.

    Parameters
    ----------
    data
        A trajectory, or positions ``(T, N, 2)``.
    states, kinds
        ``(T, N)`` and ``(N,)``, only with plain positions (defaults: see the module docstring).
    diameters
        ``(N,)`` or one number; required with plain positions, taken from a trajectory.
    contact_factor
        Multiplies the contact distance, must be positive.
    select
        NC cell kinds to include (default all).
    """
    if not (math.isfinite(contact_factor) and contact_factor > 0):
        raise ValueError(f"contact_factor must be positive, got {contact_factor}")
    pos, st, k = _frames(data, states, kinds, what="positions")
    n_frames, n = pos.shape[:2]
    if isinstance(data, Trajectory):
        if diameters is not None:
            raise ValueError("diameters comes from the trajectory; do not pass it")
        diam = data.diameters
    elif diameters is None:
        raise ValueError("cluster_count needs the cell diameters with plain positions")
    else:
        diam = _diameters(diameters, n)
    reach = contact_factor * (diam[:, None] + diam[None, :]) / 2.0
    mask = _in_box(st, k, select)
    out = np.zeros(n_frames, dtype=np.int64)
    for a in range(0, n_frames, _CHUNK):
        m = mask[a : a + _CHUNK]
        t = m.shape[0]
        touch = (_pair_distances(pos[a : a + _CHUNK]) < reach[None]) & m[:, :, None] & m[:, None]
        f, i, j = np.nonzero(touch)
        # One graph for the whole block: frame f's cell i is node f * N + i, so components
        # never cross frames and a single SciPy call labels every frame at once.
        graph = coo_matrix((np.ones(f.shape[0]), (f * n + i, f * n + j)), shape=(t * n, t * n))
        _, labels = connected_components(graph, directed=False)
        flat = np.flatnonzero(m.ravel())
        _, first = np.unique(labels[flat], return_index=True)
        out[a : a + t] = np.bincount(flat[first] // n, minlength=t)
    return out


def radius_of_gyration(
    data: Trajectory | npt.ArrayLike,
    states: npt.ArrayLike | None = None,
    kinds: npt.ArrayLike | None = None,
    *,
    select: Select = None,
) -> FloatArray:
    """Radius of gyration per frame, ``(T,)`` float64.

    Over the set ``S_t`` of selected NC cells in the box (not ``REMOVED``):
    ``sqrt(mean_{i in S_t} |r_i - r_cm|^2)`` with ``r_cm`` the mean position of ``S_t``
    (all cells weigh the same). 0 for one cell, NaN where ``S_t`` is empty.

    Parameters
    ----------
    data
        A trajectory, or positions ``(T, N, 2)``.
    states, kinds
        ``(T, N)`` and ``(N,)``, only with plain positions (defaults: see the module docstring).
    select
        NC cell kinds to include (default all).
    """
    pos, st, k = _frames(data, states, kinds, what="positions")
    mask = _in_box(st, k, select)
    n = mask.sum(axis=1)
    w = mask[..., None]
    centre = _safe_ratio(np.where(w, pos, 0.0).sum(axis=1), n[:, None])  # (T, 2)
    sq = np.where(mask, ((pos - np.nan_to_num(centre)[:, None, :]) ** 2).sum(axis=2), 0.0)
    return np.sqrt(_safe_ratio(sq.sum(axis=1), n))


# ------------------------------------------------------------------ alignment


def terminal_speed(force_gain: float, mass: float, tau: float) -> float:
    """Speed of a free cell under the constant self-driven force, ``A0 tau / m``.

    The world accelerates a cell by ``force_gain / mass`` and damps it by ``-v / tau``
    (``crestrl.world.World.step`` and :mod:`crestrl.physics.integrate`, whose trapezoidal
    damping keeps this terminal speed exact), so ``v0 = force_gain * tau / mass``: 0.2 with
    the paper's A0 = 0.4, tau = 0.5, m = 1. Call it with ``config.physics.force_gain``,
    ``config.physics.mass`` and ``config.physics.tau``. Under ``force_law = 'proportional'``
    the force varies and there is no single terminal speed.
    """
    if not (mass > 0 and tau > 0):
        raise ValueError(f"mass and tau must be positive, got mass={mass}, tau={tau}")
    return float(force_gain) * float(tau) / float(mass)


def order_parameter(
    data: Trajectory | npt.ArrayLike,
    states: npt.ArrayLike | None = None,
    kinds: npt.ArrayLike | None = None,
    *,
    v0: float,
    select: Select = None,
) -> FloatArray:
    """Polar order parameter per frame, ``(T,)`` float64.

    Over the set ``M_t`` of selected NC cells that are ``MOVING`` in frame ``t``:
    ``|sum_{i in M_t} v_i| / (|M_t| v0)``. With every cell at the terminal speed ``v0`` it is
    1 for aligned velocities and 0 for velocities that cancel; it can exceed 1 only when cells
    move faster than ``v0`` (contact pushes). Frame 0 of a simulation has zero velocities,
    hence 0. NaN where ``M_t`` is empty.

    Parameters
    ----------
    data
        A trajectory, or velocities ``(T, N, 2)``.
    states, kinds
        ``(T, N)`` and ``(N,)``, only with plain velocities (defaults: see the module
        docstring).
    v0
        Reference speed, normally :func:`terminal_speed` of the run's physics.
    select
        NC cell kinds to include (default all).
    """
    if not (math.isfinite(v0) and v0 > 0):
        raise ValueError(f"v0 must be positive and finite, got {v0}")
    vel, st, k = _frames(data, states, kinds, what="velocities")
    moving = (st == MOVING) & _selected(k, select)[None, :]
    total = np.where(moving[..., None], vel, 0.0).sum(axis=1)  # (T, 2)
    return _safe_ratio(np.hypot(total[:, 0], total[:, 1]), moving.sum(axis=1) * v0)


# ------------------------------------------------------------------ leaders and followers


def cell_progress(
    data: Trajectory | npt.ArrayLike,
    kinds: npt.ArrayLike | None = None,
    *,
    reference: ProgressReference = "nearest_placode",
) -> FloatArray:
    """Progress of each NC cell toward the placodes since frame 0, ``(T, N_nc)`` float64.

    Progress is the decrease of a distance since frame 0, ``D_i(0) - D_i(t)`` (positive when
    the cell came closer):

    - ``reference="nearest_placode"``: ``D_i`` is the centre distance to the nearest placode
      cell (works for any placode layout).
    - ``reference="row"``: ``D_i = |y_row - y_i|``, the distance to the horizontal line through
      the placodes (``y_row`` their mean y). Meant for the 3.3 layout, a placode row along the
      top wall, where it is the upward displacement; it ignores sideways detours.

    Parameters
    ----------
    data
        A trajectory, or positions ``(T, N, 2)`` that include the placodes.
    kinds
        ``(N,)``, only with plain positions; must mark at least one placode.
    reference
        Which distance, see above.
    """
    pos, _, k = _frames(data, None, kinds, what="positions")
    placode = k == PLACODE
    if not placode.any():
        raise ValueError("cell_progress needs at least one placode (kinds == PLACODE)")
    cells = pos[:, ~placode]  # (T, N_nc, 2)
    targets = pos[0, placode]  # placodes never move
    if reference == "nearest_placode":
        diff = cells[:, :, None, :] - targets[None, None, :, :]
        dist = np.sqrt((diff**2).sum(axis=3)).min(axis=2)
    elif reference == "row":
        dist = np.abs(targets[:, 1].mean() - cells[..., 1])
    else:
        raise ValueError(f"reference must be 'nearest_placode' or 'row', got {reference!r}")
    return np.asarray(dist[0][None, :] - dist, dtype=np.float64)


def leader_front_index(
    data: Trajectory | npt.ArrayLike,
    states: npt.ArrayLike | None = None,
    kinds: npt.ArrayLike | None = None,
    *,
    reference: ProgressReference = "nearest_placode",
) -> float:
    """Fraction of the frames before the first arrival in which the leaders lead.

    Frames ``t = 1 .. t_a - 1`` are counted, ``t_a`` being the first frame in which any NC cell
    is no longer ``MOVING`` (the whole trajectory if none arrives); frame 0 is left out
    because every progress is 0 there by definition. In frame ``t`` the leaders lead when the
    mean :func:`cell_progress` of the leaders is strictly greater than that of the followers
    (every cell is still moving before the first arrival, so all of them are averaged). 1
    means the leaders were ahead in every such frame, 0 in none (docs/model/measured.md 2.16 gives
    0.91-0.95 for 3.3). NaN when there are no such frames, no leaders or no followers.

    Parameters
    ----------
    data
        A trajectory, or positions ``(T, N, 2)`` that include the placodes.
    states, kinds
        ``(T, N)`` and ``(N,)``, only with plain positions; ``kinds`` must mark the placodes.
    reference
        The distance progress is measured on, see :func:`cell_progress`.
    """
    pos, st, k = _frames(data, states, kinds, what="positions")
    nc_kinds = k[k != PLACODE]
    leaders, followers = nc_kinds == LEADER, nc_kinds == FOLLOWER
    if not (leaders.any() and followers.any()):
        return math.nan
    done = (st[:, k != PLACODE] != MOVING).any(axis=1)
    t_a = int(np.argmax(done)) if done.any() else st.shape[0]
    if t_a <= 1:
        return math.nan
    prog = cell_progress(pos[:t_a], k, reference=reference)[1:]
    ahead = prog[:, leaders].mean(axis=1) > prog[:, followers].mean(axis=1)
    return float(ahead.mean())


# ------------------------------------------------------------------ summaries


def window_mean(
    values: npt.ArrayLike,
    start: int,
    stop: int,
    *,
    steps: npt.ArrayLike | None = None,
) -> float:
    """Mean of a per-frame metric over the frames with ``start <= step <= stop``.

    Both ends are included, as in "steps 50-150". NaN frames (too few cells) are skipped; the
    result is NaN when no finite value is left, e.g. when the episode ended before ``start``.

    Parameters
    ----------
    values
        ``(T,)`` one value per frame.
    start, stop
        Step range, inclusive.
    steps
        ``(T,)`` step of each frame (``trajectory.steps``; default ``0 .. T-1``).
    """
    v = np.asarray(values, dtype=np.float64)
    if v.ndim != 1:
        raise ValueError(f"values has shape {v.shape}, expected (T,)")
    st = np.arange(v.shape[0]) if steps is None else np.asarray(steps)
    if st.shape != v.shape:
        raise ValueError(f"steps has shape {st.shape}, expected {v.shape}")
    pick = v[(st >= start) & (st <= stop) & np.isfinite(v)]
    return float(pick.mean()) if pick.size else math.nan


def summarize(
    traj: Trajectory,
    *,
    v0: float,
    window: tuple[int, int] = (50, 150),
    contact_factor: float = 1.0,
    select: Select = None,
    reference: ProgressReference = "nearest_placode",
) -> dict[str, float | int | None]:
    """The collective metrics of one trajectory, as a JSON-ready dictionary.

    Keys (NaN is reported as ``None``):

    - ``cells``: number of selected NC cells; ``arrived``: how many of them arrived.
    - ``first_arrival_step``, ``steps_to_50pct``, ``steps_to_90pct``: from
      :func:`first_arrival_step` and :func:`group_arrival_step`.
    - ``nearest_neighbour_distance``, ``clusters``, ``radius_of_gyration``, ``order``: the
      :func:`window_mean` over ``window`` (steps, inclusive) of
      :func:`mean_nearest_neighbour_distance`, :func:`cluster_count`,
      :func:`radius_of_gyration` and :func:`order_parameter` (with ``v0``).
    - ``leader_front_index``: :func:`leader_front_index` (always over leaders and followers,
      whatever ``select``).
    """
    start, stop = window
    arrival = _arrival_array(traj, None, select)
    per_frame = {
        "nearest_neighbour_distance": mean_nearest_neighbour_distance(traj, select=select),
        "clusters": cluster_count(traj, contact_factor=contact_factor, select=select),
        "radius_of_gyration": radius_of_gyration(traj, select=select),
        "order": order_parameter(traj, v0=v0, select=select),
    }
    out: dict[str, float | int | None] = {
        "cells": int(arrival.shape[0]),
        "arrived": int((arrival >= 0).sum()),
        "first_arrival_step": first_arrival_step(traj, select=select),
        "steps_to_50pct": group_arrival_step(traj, 0.5, select=select),
        "steps_to_90pct": group_arrival_step(traj, 0.9, select=select),
    }
    for name, values in per_frame.items():
        out[name] = window_mean(values, start, stop, steps=traj.steps)
    out["leader_front_index"] = leader_front_index(traj, reference=reference)
    return {k: None if isinstance(v, float) and math.isnan(v) else v for k, v in out.items()}
