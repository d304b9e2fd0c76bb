"""The one simulation world: NC cells, placode cells, the Sdf1 and C3a fields and arrival.

The world knows nothing of RL. It holds ``n_worlds`` independent copies of one scenario (a
batch, B) so that many episodes run through the compiled kernels at once; a single box is
simply ``n_worlds = 1``. Each :meth:`World.step` takes one unit direction per NC cell and world
(the "action" of the paper: psi as a vector), applies the forces of section 2.1 with the
leapfrog of eqs. 5-7, applies the arrival rule, and advances C3a by ``c3a_substeps`` FTCS
substeps with the cells at their new positions (section 2.2). Environments, the agent-based
model and the experiments all wrap a ``World``.

Particle arrays hold the NC cells first (leaders, then followers), then the placodes, so the
contact kernel sees placodes as fixed obstacles. Shapes: B worlds, N NC cells, P placodes,
M = N + P particles.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from functools import lru_cache
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from crestrl.config import Config, with_paper_fields
from crestrl.errors import ConfigError, StartError
from crestrl.fields import kernels as fk
from crestrl.fields import nested_kernels as nk
from crestrl.fields.gradient import UNIT_EPS, interpolate, ring_gradient, unit
from crestrl.fields.grid import Grid
from crestrl.kinds import ARRIVED, FOLLOWER, LEADER, MOVING, PLACODE, REMOVED
from crestrl.physics.forces import contact_acceleration_reference
from crestrl.physics.integrate import final_kick, half_kick_drift
from crestrl.physics.kernels import contact_acceleration, leapfrog_batch

__all__ = [
    "ARRIVED",
    "FOLLOWER",
    "LEADER",
    "MOVING",
    "PLACODE",
    "REMOVED",
    "Sensing",
    "StepResult",
    "World",
    "c3a_source_values",
    "cell_weights",
    "sdf1_field",
]


Array = NDArray[np.float64]

# Arithmetic of the cheap C3a schemes' fields. float64 as on the paper's grid: in float32 a
# walled-in cell's field stops short of C0 by an ulp and gives it a cue it has not there.
_CHEAP_DTYPE = np.float64


@dataclass(frozen=True)
class Sensing:
    """What each NC cell senses at its current position; arrays over (B, N) cells.

    ``sdf1`` and ``c3a`` are unit gradient directions (B, N, 2), exactly zero where the
    gradient vanishes; ``*_norm`` are the raw gradient magnitudes (B, N). ``c3a`` excludes each
    cell's own secretion (config ``c3a.sensing``). ``moving`` marks cells that have not arrived;
    ``raw_mix`` those whose agent-based rule mixes raw gradients (their kind's ``cue_mix``).
    """

    positions: Array
    sdf1: Array
    c3a: Array
    sdf1_norm: Array
    c3a_norm: Array
    kinds: NDArray[np.int8]
    moving: NDArray[np.bool_]
    raw_mix: NDArray[np.bool_]


@dataclass(frozen=True)
class StepResult:
    """Outcome of one step, per world: ``arrived`` (B, N) marks cells that arrived in this step;
    ``terminated`` (B,) every required cell has arrived; ``truncated`` (B,) max_steps came first.
    Worlds that had already ended before the step are neither stepped nor reported again.
    """

    arrived: NDArray[np.bool_]
    terminated: NDArray[np.bool_]
    truncated: NDArray[np.bool_]
    stepped: NDArray[np.bool_]


@lru_cache(maxsize=16)
def cell_weights(cfg: Config) -> Array:
    """``w_local`` of every NC cell (N,), leaders first: the weight of the local C3a cue in
    the agent-based direction and in the reward (paper 3.2)."""
    leader = np.arange(cfg.n_cells) < cfg.leaders.count
    return np.where(leader, cfg.leaders.w_local, cfg.followers.w_local).astype(np.float64)


def c3a_source_values(cfg: Config) -> Array:
    """The value each NC cell holds its C3a nodes at (N,), leaders first: ``c3a.source_value``
    times the kind's ``c3a.*_source_factor``; 0 = the cell holds no node
    (docs/model/open-choices.md 2.19)."""
    c = cfg.c3a
    leader = np.arange(cfg.n_cells) < cfg.leaders.count
    factor = np.where(leader, c.leader_source_factor, c.follower_source_factor)
    return (c.source_value * factor).astype(np.float64)


def sdf1_field(cfg: Config) -> Array:
    """The stationary Sdf1 field (docs/model/physics.md 2.3), computed once per scenario and cached.

    FTCS from zero with the placode nodes held at ``sdf1.source_value`` for
    ``sdf1.warmup_time``, then frozen; shape (n, n), read-only.
    """
    grid = Grid(cfg.box.size, cfg.grid.spacing)
    s = cfg.sdf1
    c = np.zeros(grid.shape)
    table = grid.source_table(np.asarray(cfg.placode_positions()), cfg.placodes.diameter / 2)
    held = table[table >= 0].astype(np.int64)
    r = s.diffusivity * s.dt / cfg.grid.spacing**2
    fk.diffuse(
        c,
        held,
        s.source_value,
        r,
        s.decay * s.dt,
        s.boundary == "absorbing",
        cfg.sdf1_substeps,
    )
    c.setflags(write=False)
    return c


class World:
    """A batch of ``n_worlds`` boxes of one scenario. See the module docstring.

    Args:
        config: a validated :class:`~crestrl.config.Config`.
        n_worlds: number of independent copies stepped together (B).
    """

    def __init__(self, config: Config, n_worlds: int = 1) -> None:
        if n_worlds < 1:
            raise ValueError(f"n_worlds must be >= 1, got {n_worlds}")
        self.config = cfg = config
        self.n_worlds = n_worlds
        self.grid = Grid(cfg.box.size, cfg.grid.spacing)
        self.n_cells = nc = cfg.n_cells
        placodes = np.asarray(cfg.placode_positions(), dtype=np.float64).reshape(-1, 2)
        self.n_placodes = placodes.shape[0]
        m = nc + self.n_placodes
        self.kinds = np.empty(m, dtype=np.int8)
        self.kinds[: cfg.leaders.count] = LEADER
        self.kinds[cfg.leaders.count : nc] = FOLLOWER
        self.kinds[nc:] = PLACODE
        self.diameters = np.full(m, cfg.cells.diameter)
        self.diameters[nc:] = cfg.placodes.diameter
        self.w_local = cell_weights(cfg)
        # Per cell: the force law (True = proportional) and the agent-based cue mix (True =
        # raw gradients), each from its kind's keys (docs/model/open-choices.md 2.19).
        leader = np.arange(nc) < cfg.leaders.count
        laws = [
            t.force_law if t.force_law != "physics" else cfg.physics.force_law
            for t in (cfg.leaders, cfg.followers)
        ]
        self.proportional = np.where(leader, laws[0], laws[1]) == "proportional"
        self.raw_mix = np.where(leader, cfg.leaders.cue_mix, cfg.followers.cue_mix) == "raw"
        self.c3a_values = c3a_source_values(cfg)
        self.placode_positions = placodes
        self.sdf1 = sdf1_field(cfg)
        self._c3a_r = cfg.c3a.diffusivity * cfg.c3a.dt / cfg.grid.spacing**2
        self._required = (
            self.kinds[:nc] == LEADER
            if cfg.arrival.required == "leaders"
            else np.ones(nc, dtype=bool)
        )
        if not self._required.any():
            raise ConfigError(
                "arrival.required = 'leaders' needs at least one leader (leaders.count >= 1)"
            )
        b = n_worlds
        self.positions = np.zeros((b, m, 2))
        self.positions[:, nc:] = placodes
        self.velocities = np.zeros((b, m, 2))
        self.states = np.full((b, m), MOVING, dtype=np.int8)
        self.states[:, nc:] = ARRIVED  # placodes are fixed targets
        self.arrival_step = np.full((b, nc), -1, dtype=np.int64)
        # Height (y) of each cell's centre when it was counted arrived; NaN before.
        self.arrival_y = np.full((b, nc), np.nan)
        self.step_count = np.zeros(b, dtype=np.int64)
        self.ended = np.ones(b, dtype=bool)  # no episode until reset
        self._accel_contact = np.zeros((b, m, 2))
        self.c3a: Array | None = None
        # The shared field (every cell held) is what cells sense under c3a.sensing = 'ring';
        # under 'others' only drawings and recorded frames read it, so a caller that needs
        # neither may set this False to skip it (world.c3a then keeps its last values).
        self.keep_shared_c3a = True
        # Paper-scheme C3a fields that one substep leaves bit for bit unchanged skip the rest
        # of their substeps (crestrl.fields.kernels.diffuse_sources): the same fields, less
        # work; False runs every substep (for the test that they agree and the benchmark).
        self.settle_c3a = True
        #: Paper-scheme C3a jobs (one field, one particle step) run and settled so far.
        self.c3a_jobs = 0
        self.c3a_jobs_settled = 0
        self.c3a_others: Array | None = None
        self.c3a_leaders: Array | None = None
        # Cells that read C3a from a field of their own (made by every other cell): all of
        # them under the paper's rule, only the leaders when followers sense leader C3a.
        nl = cfg.leaders.count
        leader_sourced = cfg.c3a.follower_sources == "leaders" and cfg.followers.count > 0
        self.n_own_c3a = nl if leader_sourced else nc
        # Own fields come in groups of cells sharing one set of sources: NC cells 0 .. stop-1
        # (the leaders, or every NC cell), the cell itself left out.
        self._own_groups: list[tuple[slice, int]] = []
        if nl:
            lead_stop = nl if cfg.c3a.leader_sources == "leaders" else nc
            self._own_groups.append((slice(0, nl), lead_stop))
        if self.n_own_c3a > nl:
            self._own_groups.append((slice(nl, nc), nc))
        # The cheap schemes (c3a.scheme, docs/model/cheap-fields.md 2.18): the shared field and one
        # coarse field per sensing cell on the coarse grid, and for 'window' one window of the grid
        # per sensing cell with its lower-left node (-1 before its first step).
        self.c3a_scheme = cfg.c3a.scheme if cfg.c3a.enabled else "paper"
        cheap = self.c3a_scheme != "paper"
        self.coarse_grid = Grid(cfg.box.size, cfg.c3a.coarse_spacing) if cheap else self.grid
        self.c3a_coarse: Array | None = None
        self.c3a_window: Array | None = None
        self.c3a_origin: NDArray[np.int64] | None = None
        # Sources of each own field (n_own, N): every other cell, or for leaders under
        # c3a.leader_sources = 'leaders' the other leaders.
        own = np.arange(nc)[: self.n_own_c3a, None]
        src = np.arange(nc)[None, :]
        every = cfg.c3a.leader_sources == "all"
        self._c3a_sources = (own != src) & ((own >= nl) | (src < nl) | every)
        if cfg.c3a.enabled and self.c3a_scheme == "paper":
            self.c3a = np.zeros((b, *self.grid.shape))
            if cfg.c3a.sensing == "others" and self.n_own_c3a:
                self.c3a_others = np.zeros((b, self.n_own_c3a, *self.grid.shape))
            if leader_sourced:
                self.c3a_leaders = np.zeros((b, *self.grid.shape))
        elif cfg.c3a.enabled:
            shape = self.coarse_grid.shape
            width = 2 * cfg.c3a.window_half_width + 1 if self.c3a_scheme == "window" else 0
            self.c3a = np.zeros((b, *shape), dtype=_CHEAP_DTYPE)
            self.c3a_coarse = np.zeros((b, self.n_own_c3a, *shape), dtype=_CHEAP_DTYPE)
            self.c3a_window = np.zeros((b, self.n_own_c3a, width, width), dtype=_CHEAP_DTYPE)
            self.c3a_origin = np.full((b, self.n_own_c3a, 2), -1, dtype=np.int64)

    # ------------------------------------------------------------------ set-up

    def reset(
        self,
        rngs: Sequence[np.random.Generator] | np.random.Generator | None = None,
        positions: Array | None = None,
        worlds: Sequence[int] | NDArray[np.int64] | None = None,
    ) -> Sensing:
        """Start new episodes in ``worlds`` (default: all) and return the sensing of all.

        Starts come from ``positions`` ((len(worlds), N, 2) or (N, 2)) when given, else from
        the config's start layout, one generator per reset world (a single generator is
        accepted for a single world).
        """
        cfg = self.config
        nc = self.n_cells
        idx = np.arange(self.n_worlds) if worlds is None else np.asarray(worlds, dtype=np.int64)
        if isinstance(rngs, np.random.Generator):
            rngs = [rngs]
        if positions is not None:
            pos = np.asarray(positions, dtype=np.float64)
            pos = np.broadcast_to(pos, (len(idx), nc, 2)) if pos.ndim == 2 else pos
            if pos.shape != (len(idx), nc, 2):
                raise ValueError(
                    f"positions must have shape ({len(idx)}, {nc}, 2), got {np.shape(positions)}"
                )
        elif cfg.start.layout == "explicit":
            pos = np.broadcast_to(
                np.asarray(cfg.start.positions, dtype=np.float64), (len(idx), nc, 2)
            )
        else:
            if rngs is None or len(rngs) != len(idx):
                raise ValueError("reset needs one generator per reset world for a random start")
            pos = np.stack([self._draw_start(r) for r in rngs])
        self.positions[idx, :nc] = pos
        self.velocities[idx] = 0.0
        self.states[idx, :nc] = MOVING
        self.arrival_step[idx] = -1
        self.arrival_y[idx] = np.nan
        self.step_count[idx] = 0
        self.ended[idx] = False
        self._accel_contact[idx] = self._contact(idx)
        if self.c3a is not None:
            self.c3a[idx] = 0.0
        if self.c3a_others is not None:
            self.c3a_others[idx] = 0.0
        if self.c3a_leaders is not None:
            self.c3a_leaders[idx] = 0.0
        if self.c3a_coarse is not None:
            self.c3a_coarse[idx] = 0.0
        if self.c3a_window is not None and self.c3a_origin is not None:
            self.c3a_window[idx] = 0.0
            self.c3a_origin[idx] = -1
        return self.sense()

    def field_arrays(self) -> dict[str, NDArray[Any]]:
        """The C3a state of the worlds by name, the arrays themselves (in :meth:`state_dict`)."""
        arrays = {
            "c3a": self.c3a,
            "c3a_others": self.c3a_others,
            "c3a_leaders": self.c3a_leaders,
            "c3a_coarse": self.c3a_coarse,
            "c3a_window": self.c3a_window,
            "c3a_origin": self.c3a_origin,
        }
        return {k: v for k, v in arrays.items() if v is not None}

    def _state_arrays(self) -> dict[str, NDArray[Any]]:
        """The arrays of :meth:`state_dict` themselves, by name."""
        return {
            "positions": self.positions,
            "velocities": self.velocities,
            "states": self.states,
            "arrival_step": self.arrival_step,
            "arrival_y": self.arrival_y,
            "step_count": self.step_count,
            "ended": self.ended,
            # the contact acceleration of the last step: the leapfrog's next half kick uses it
            "accel_contact": self._accel_contact,
            **self.field_arrays(),
        }

    def state_dict(self) -> dict[str, NDArray[Any]]:
        """Copies of every array the worlds' future depends on: positions, velocities, cell
        states, arrival steps and heights, step counts, ended flags, the contact acceleration
        of the last step and the C3a fields (:meth:`field_arrays`). With
        :meth:`load_state_dict` the worlds go on exactly as they would have (episode starts
        come from their env's seeds, not from the world)."""
        return {k: v.copy() for k, v in self._state_arrays().items()}

    def load_state_dict(self, state: Mapping[str, ArrayLike]) -> None:
        """Restore what :meth:`state_dict` gave into this world of the same scenario and size.

        A state taken on the paper's C3a fields (no ``c3a_coarse``) switches a world still on a
        cheap scheme to them first (:meth:`use_paper_fields`, as multi-fidelity training had
        done before the state was taken). Refused with a ValueError naming the array (missing,
        unknown, or of another shape) before any array is overwritten; a world switched to
        the paper's fields for the state stays switched.
        """
        if self.c3a_scheme != "paper" and "c3a" in state and "c3a_coarse" not in state:
            self.use_paper_fields()
        mine = self._state_arrays()
        missing, unknown = sorted(mine.keys() - state.keys()), sorted(state.keys() - mine.keys())
        if missing or unknown:
            what = [f"lacks {missing}"] if missing else []
            what += [f"has {unknown}, which this world has not"] if unknown else []
            raise ValueError(f"world state {' and '.join(what)} (C3a scheme {self.c3a_scheme!r})")
        arrays = {k: np.asarray(state[k]) for k in mine}
        for k, arr in arrays.items():
            if arr.shape != mine[k].shape:
                raise ValueError(
                    f"world state {k!r} has shape {arr.shape}, this world {mine[k].shape}"
                )
        for k, arr in arrays.items():
            mine[k][...] = arr

    def use_paper_fields(self) -> None:
        """Switch a cheap C3a scheme to the paper's fields, carrying the fields over.

        Each coarse field is interpolated onto the grid and its window pasted in; from the next
        step on the world runs eq. 9 on the grid (multi-fidelity training,
        docs/model/cheap-fields.md 2.18).
        """
        if self.c3a_scheme == "paper":
            return
        assert self.c3a is not None and self.c3a_coarse is not None
        assert self.c3a_window is not None and self.c3a_origin is not None
        cfg = self.config = with_paper_fields(self.config)
        n, hc = self.grid.n, float(self.coarse_grid.spacing)
        iy, ix = np.divmod(np.arange(n * n), n)
        nodes = np.stack([ix, iy], axis=1) * float(self.grid.spacing)
        nb, n_own = self.n_worlds, self.n_own_c3a
        shared = np.stack([interpolate(self.c3a[b], nodes, hc).reshape(n, n) for b in range(nb)])
        others = np.zeros((nb, n_own, n, n))
        width = self.c3a_window.shape[2]
        for b in range(nb):
            for f in range(n_own):
                others[b, f] = interpolate(self.c3a_coarse[b, f], nodes, hc).reshape(n, n)
                oy, ox = self.c3a_origin[b, f]
                if width and oy >= 0:
                    others[b, f, oy : oy + width, ox : ox + width] = self.c3a_window[b, f]
        self.c3a = shared
        self.c3a_others = others if cfg.c3a.sensing == "others" and n_own else None
        self.c3a_coarse = self.c3a_window = self.c3a_origin = None
        self.c3a_scheme = "paper"

    def remove_cells(self, worlds: Sequence[int], cells: Sequence[int] | NDArray[np.int64]) -> None:
        """Take NC cells ``cells`` out of worlds ``worlds`` (state ``REMOVED``), e.g. before step 0.

        A removed cell neither moves, touches, secretes C3a nor counts as a target, as after
        arrival under ``arrival.rule = "remove"``; it never arrives.
        """
        idx = np.asarray(worlds, dtype=np.int64)
        cols = np.asarray(cells, dtype=np.int64)
        if np.any((cols < 0) | (cols >= self.n_cells)):
            raise ValueError(f"cells must be NC cells 0 .. {self.n_cells - 1}, got {cols.tolist()}")
        self.states[np.ix_(idx, cols)] = REMOVED
        self.velocities[np.ix_(idx, cols)] = 0.0
        self._accel_contact[idx] = self._contact(idx)

    def _draw_start(self, rng: np.random.Generator) -> Array:
        """Uniform random non-overlapping centres by rejection, (N, 2)."""
        cfg = self.config
        d = cfg.cells.diameter
        r = d / 2
        st = cfg.start
        nl = cfg.leaders.count
        lo = np.empty((self.n_cells, 2))
        hi = np.empty((self.n_cells, 2))
        if st.layout == "uniform":
            lo[:], hi[:] = r, cfg.box.size - r
        else:
            for key, cells in (
                ("leader_region", slice(0, nl)),
                ("follower_region", slice(nl, self.n_cells)),
            ):
                region = getattr(st, key) or st.region
                x0, x1, y0, y1 = region
                lo[cells], hi[cells] = (x0 + r, y0 + r), (x1 - r, y1 - r)
                if cells.stop > cells.start and np.any(hi[cells] <= lo[cells]):
                    name = key if getattr(st, key) else "region"
                    raise ConfigError(f"start.{name} = {list(region)} cannot hold one cell")
        contact = (d + cfg.placodes.diameter) / 2 + st.placode_clearance
        placed = np.empty((self.n_cells, 2))
        count = 0
        for _ in range(st.max_tries):
            p = lo[count] + (hi[count] - lo[count]) * rng.random(2)
            if np.any(np.hypot(*(self.placode_positions - p).T) <= contact):
                continue
            if count and np.any(np.hypot(*(placed[:count] - p).T) < d):
                continue
            placed[count] = p
            count += 1
            if count == self.n_cells:
                return placed
        raise StartError(
            f"could not place {self.n_cells} non-overlapping cells (start.layout = "
            f"{st.layout!r}, region {list(st.region)}) within start.max_tries = {st.max_tries}"
        )

    # ------------------------------------------------------------------ dynamics

    def _contact(self, idx: NDArray[np.int64]) -> Array:
        """Contact acceleration at the current positions of worlds ``idx``, (len, M, 2)."""
        p = self.config.physics
        out = np.zeros((len(idx), *self.positions.shape[1:]))
        for k, b in enumerate(idx):
            active = self.states[b] != REMOVED
            args = (
                self.positions[b],
                self.diameters,
                active,
                self.config.box.size,
                p.repulsion_strength,
                p.repulsion_length,
                p.contact_mass,
            )
            if p.neighbors == "dense":
                out[k] = contact_acceleration_reference(*args)
            else:
                contact_acceleration(*args, out[k])
        return out

    def self_force_magnitude(self, sensing: Sensing) -> Array:
        """A in eq. 1 for every NC cell (B, N): constant, or proportional to |grad C|, by the
        law of the cell's kind (``*.force_law``, default ``physics.force_law``).

        The proportional law uses the gradient a cell's guidance weighs:
        A = gain ((1 - w) |grad Sdf1| + w |grad C3a|). Under the constant law a cell for which
        that weighed gradient is zero gets A = 0 when ``physics.rest_without_cue`` is set.
        """
        p = self.config.physics
        w = self.w_local
        cue = (1 - w) * sensing.sdf1_norm + w * sensing.c3a_norm
        mag = np.full((self.n_worlds, self.n_cells), p.force_gain)
        if p.rest_without_cue:
            # The threshold of the sensing's unit vectors: no cue, no direction.
            mag[cue <= UNIT_EPS] = 0.0
        return np.where(self.proportional, p.force_gain * cue, mag)

    def step(self, directions: Array, sensing: Sensing | None = None) -> StepResult:
        """Advance every running world one particle step.

        Args:
            directions: (B, N, 2) force directions, normalised here; a zero row means no
                self-driven force. Arrived and removed cells ignore theirs.
            sensing: the last :meth:`sense`, needed by the proportional force law and by
                ``physics.rest_without_cue`` (recomputed when omitted).
        """
        cfg = self.config
        ph = cfg.physics
        nc, nb = self.n_cells, self.n_worlds
        directions = np.asarray(directions, dtype=np.float64).reshape(nb, nc, 2)
        running = ~self.ended
        mobile = (self.states == MOVING) & running[:, None]
        mobile[:, nc:] = False
        if self.proportional.any() or ph.rest_without_cue:
            mag = self.self_force_magnitude(sensing if sensing is not None else self.sense())
        else:
            mag = np.full((nb, nc), ph.force_gain)
        drive = np.zeros_like(self.positions)
        drive[:, :nc] = unit(directions) * (mag / ph.mass)[..., None]
        drive[~mobile] = 0.0
        active = self.states != REMOVED

        if ph.neighbors == "dense":
            self._step_reference(drive, mobile)
        else:
            leapfrog_batch(
                self.positions,
                self.velocities,
                self._accel_contact,
                drive,
                mobile,
                active,
                self.diameters,
                cfg.box.size,
                ph.repulsion_strength,
                ph.repulsion_length,
                ph.contact_mass,
                ph.dt,
                ph.tau,
            )
        self.step_count[running] += 1
        arrived = self._apply_arrival(running)
        if self.c3a is not None:
            self.advance_c3a(np.flatnonzero(running))
        done = np.all((self.arrival_step >= 0) | ~self._required, axis=1)
        terminated = running & done
        truncated = running & ~done & (self.step_count >= cfg.episode.max_steps)
        self.ended |= terminated | truncated
        return StepResult(
            arrived=arrived, terminated=terminated, truncated=truncated, stepped=running
        )

    def _step_reference(self, drive: Array, mobile: NDArray[np.bool_]) -> None:
        """Readable NumPy version of :func:`crestrl.physics.kernels.leapfrog_batch`."""
        ph = self.config.physics
        m3 = mobile[..., None]
        accel = np.where(m3, drive + self._accel_contact, 0.0)
        new_pos, v_half = half_kick_drift(self.positions, self.velocities, accel, ph.dt, ph.tau)
        self.positions = np.where(m3, new_pos, self.positions)
        self._accel_contact = self._contact(np.arange(self.n_worlds))
        accel_new = np.where(m3, drive + self._accel_contact, 0.0)
        self.velocities = np.where(m3, final_kick(v_half, accel_new, ph.dt, ph.tau), 0.0)

    def _apply_arrival(self, running: NDArray[np.bool_]) -> NDArray[np.bool_]:
        """Mark cells touching a placode (or, for 'chain', an arrived cell); (B, N) new ones."""
        cfg = self.config
        nc = self.n_cells
        moving = (self.states[:, :nc] == MOVING) & running[:, None]
        hit = np.zeros_like(moving)
        if not moving.any():
            return hit
        # Targets: the placodes always; for 'chain' also every cell frozen in an earlier step
        # (a cell touching one that arrives in this step arrives on the next).
        # Distances are taken to the target particles only (those that are a target in some
        # world): N x P per world for 'remove' and 'stay', not N x M, which made a step of
        # hundreds of cells quadratic in N. For 'chain' the arrived cells join the columns.
        if cfg.arrival.rule == "chain":
            target = self.states == ARRIVED
            cols = np.flatnonzero(target.any(axis=0))
            target = target[:, cols]
        else:
            cols = np.flatnonzero(self.kinds == PLACODE)
            target = np.ones((1, len(cols)), dtype=bool)
        p = self.positions
        diff = p[:, :nc, None, :] - p[:, None, cols, :]
        dist = np.sqrt((diff**2).sum(-1))  # (B, N, T)
        reach = (self.diameters[:nc, None] + self.diameters[None, cols]) / 2
        touch = (dist <= reach) & target[:, None, :]
        limit = cfg.arrival.chain_max_distance
        if cfg.arrival.rule == "chain" and limit > 0:
            # Touching an arrived cell counts only within `limit` of the nearest placode.
            placode = self.kinds[cols] == PLACODE
            gap = p[:, :nc, None, :] - self.placode_positions[None, None, :, :]
            near = np.sqrt((gap**2).sum(-1)).min(axis=2) <= limit  # (B, N)
            touch &= placode[None, None, :] | near[:, :, None]
        hit = moving & touch.any(axis=2)
        if hit.any():
            b, i = np.nonzero(hit)
            self.arrival_step[b, i] = self.step_count[b]
            self.arrival_y[b, i] = p[b, i, 1]
            self.states[b, i] = REMOVED if cfg.arrival.rule == "remove" else ARRIVED
            self.velocities[b, i] = 0.0
            if cfg.arrival.rule == "remove":
                worlds = np.unique(b)
                self._accel_contact[worlds] = self._contact(worlds)
        return hit

    def advance_c3a(self, idx: NDArray[np.int64]) -> None:
        """One particle step of C3a in worlds ``idx``, every non-removed cell held as a source
        at its current position at its kind's value (:func:`c3a_source_values`; called by
        :meth:`step`; a replay of recorded positions calls it directly)."""
        if self.c3a_scheme != "paper":
            self._advance_cheap_c3a(idx)
            return
        cfg = self.config.c3a
        assert self.c3a is not None
        nc = self.n_cells
        radius = self.config.cells.diameter / 2
        nl = self.config.leaders.count
        n_own = self.n_own_c3a
        # One table per stepped world: the nodes each secreting cell holds (Grid.source_table).
        tables = fk.source_tables(
            np.ascontiguousarray(self.positions[idx, :nc]),
            (self.states[idx, :nc] != REMOVED) & (self.c3a_values > 0),
            radius,
            self.grid.n,
            float(self.grid.spacing),
        )
        ti = np.arange(len(idx))
        none = np.full(len(idx), -1, dtype=np.int64)  # no source left out
        jobs = []
        if self.keep_shared_c3a or self.c3a_others is None:
            jobs.append(self._c3a_jobs(fk.SHARED, idx, ti, none, nc))
        if self.c3a_leaders is not None:
            jobs.append(self._c3a_jobs(fk.LEADERS, idx, ti, none, nl))
        if self.c3a_others is not None:
            # Only moving cells sense, so the fields of arrived cells are no longer advanced
            # (they stay as they were on arrival); removal and chain arrival shrink the work.
            moving = self.states[idx, :n_own] == MOVING
            for cells, stop in self._own_groups:
                row, col = np.nonzero(moving[:, cells])
                own = (col + cells.start).astype(np.int64)
                jobs.append(self._c3a_jobs(fk.OWN, idx[row], row, own, stop, slots=own))
        empty = np.zeros((0, *self.grid.shape))
        all_jobs = np.concatenate(jobs)
        self.c3a_jobs += len(all_jobs)
        self.c3a_jobs_settled += fk.diffuse_sources(
            self.c3a,
            empty if self.c3a_leaders is None else self.c3a_leaders,
            empty[None] if self.c3a_others is None else self.c3a_others,
            tables,
            all_jobs,
            self.c3a_values,
            self._c3a_r,
            cfg.decay * cfg.dt,
            cfg.boundary == "absorbing",
            self.config.c3a_substeps,
            settle=self.settle_c3a,
        )

    @staticmethod
    def _c3a_jobs(
        kind: int,
        worlds: NDArray[np.int64],
        tables: NDArray[np.int64],
        exclude: NDArray[np.int64],
        stop: int,
        slots: NDArray[np.int64] | None = None,
    ) -> NDArray[np.int64]:
        """Job rows of :func:`crestrl.fields.kernels.diffuse_sources`, one per world given."""
        jobs = np.empty((len(worlds), 6), dtype=np.int64)
        jobs[:, fk.JOB_FIELD] = kind
        jobs[:, fk.JOB_WORLD] = worlds
        jobs[:, fk.JOB_TABLE] = tables
        jobs[:, fk.JOB_SLOT] = 0 if slots is None else slots
        jobs[:, fk.JOB_EXCLUDE] = exclude
        jobs[:, fk.JOB_STOP] = stop
        return jobs

    def _advance_cheap_c3a(self, idx: NDArray[np.int64]) -> None:
        """The cheap schemes: every world and sensing cell in one compiled call."""
        cfg = self.config.c3a
        assert self.c3a is not None and self.c3a_coarse is not None
        assert self.c3a_window is not None and self.c3a_origin is not None
        nc = self.n_cells
        run = np.zeros(self.n_worlds, dtype=bool)
        run[idx] = True
        secreting = (self.states[:, :nc] != REMOVED) & (self.c3a_values > 0)
        positions = np.ascontiguousarray(self.positions[:, :nc])
        hc = float(self.coarse_grid.spacing)
        dt_c = self.config.physics.dt / cfg.coarse_substeps
        dt_w = self.config.physics.dt / cfg.window_substeps
        common: dict[str, Any] = {
            "radius": self.config.cells.diameter / 2,
            "value": self.c3a_values,
            "absorbing": cfg.boundary == "absorbing",
        }
        nk.advance_coarse(
            positions,
            secreting & run[:, None],
            run,
            self.c3a,
            coarse_spacing=hc,
            r=cfg.diffusivity * dt_c / hc**2,
            decay_dt=cfg.decay * dt_c,
            substeps=cfg.coarse_substeps,
            **common,
        )
        if not self.n_own_c3a:
            return
        # Only moving cells sense: the fields of arrived cells stay as they were on arrival.
        advance = (self.states[:, : self.n_own_c3a] == MOVING) & run[:, None]
        nk.advance_nested(
            positions,
            secreting,
            advance,
            self._c3a_sources,
            self.c3a_coarse,
            self.c3a_window,
            self.c3a_origin,
            n=self.grid.n,
            spacing=float(self.grid.spacing),
            coarse_spacing=hc,
            r_coarse=cfg.diffusivity * dt_c / hc**2,
            decay_coarse=cfg.decay * dt_c,
            r_window=cfg.diffusivity * dt_w / float(self.grid.spacing) ** 2,
            decay_window=cfg.decay * dt_w,
            coarse_substeps=cfg.coarse_substeps,
            window_substeps=cfg.window_substeps,
            **common,
        )

    # ------------------------------------------------------------------ sensing

    def sdf1_gradient(self, points: Array) -> Array:
        """Raw Sdf1 gradient at arbitrary points (M, 2) -> (M, 2) (bilinear, see fields)."""
        cfg = self.config
        pts = np.ascontiguousarray(points, dtype=np.float64).reshape(-1, 2)
        return fk.gradient_at(self.sdf1, pts, cfg.grid.spacing, cfg.sdf1.boundary == "absorbing")

    def probe(self, points: Array) -> Sensing:
        """What a lone cell would sense at each of ``points`` (M, 2): one world of M probes.

        Only Sdf1 is sensed (C3a reads zero); used to map a policy over the box (Fig. 4).
        """
        pts = np.asarray(points, dtype=np.float64).reshape(1, -1, 2)
        g = self.sdf1_gradient(pts).reshape(pts.shape)
        zeros = np.zeros_like(g)
        m = pts.shape[1]
        return Sensing(
            positions=pts.copy(),
            sdf1=unit(g),
            c3a=zeros,
            sdf1_norm=np.hypot(g[..., 0], g[..., 1]),
            c3a_norm=zeros[..., 0],
            kinds=np.full((1, m), LEADER, dtype=np.int8),
            moving=np.ones((1, m), dtype=bool),
            raw_mix=np.full((1, m), self.config.leaders.cue_mix == "raw"),
        )

    def sense(self) -> Sensing:
        """Gradients at every NC cell's centre (see :class:`Sensing`)."""
        cfg = self.config
        nb, nc = self.n_worlds, self.n_cells
        pos = np.ascontiguousarray(self.positions[:, :nc]).reshape(nb * nc, 2)
        g_s = self.sdf1_gradient(pos)
        g_c3 = np.zeros((nb, nc, 2))
        absorbing = cfg.c3a.boundary == "absorbing"
        n_own = self.n_own_c3a
        pos3 = pos.reshape(nb, nc, 2)
        if self.c3a_coarse is not None and n_own:
            assert self.c3a_window is not None and self.c3a_origin is not None
            g_c3[:, :n_own] = nk.nested_gradient(
                self.c3a_coarse,
                self.c3a_window,
                self.c3a_origin,
                np.ascontiguousarray(pos3[:, :n_own]),
                cfg.grid.spacing,
                float(self.coarse_grid.spacing),
                absorbing,
            )
        elif self.c3a is not None and n_own:
            own_pos = np.ascontiguousarray(pos3[:, :n_own]).reshape(nb * n_own, 2)
            if self.c3a_others is not None:
                g = fk.gradient_at_each(
                    self.c3a_others.reshape(nb * n_own, *self.grid.shape),
                    own_pos,
                    cfg.grid.spacing,
                    absorbing,
                )
            else:
                g = np.concatenate(
                    [
                        ring_gradient(
                            self.c3a[b],
                            own_pos[b * n_own : (b + 1) * n_own],
                            cfg.c3a.ring_radius,
                            16,
                            cfg.grid.spacing,
                            cfg.c3a.boundary,
                        )
                        for b in range(nb)
                    ]
                )
            g_c3[:, :n_own] = g.reshape(nb, n_own, 2)
        if self.c3a_leaders is not None:
            # A follower is not a source of the leader field, so it reads it directly.
            for b in range(nb):
                g_c3[b, n_own:] = fk.gradient_at(
                    self.c3a_leaders[b],
                    np.ascontiguousarray(pos3[b, n_own:]),
                    cfg.grid.spacing,
                    absorbing,
                )
        g_s3 = g_s.reshape(nb, nc, 2)
        return Sensing(
            positions=pos.reshape(nb, nc, 2),
            sdf1=unit(g_s3),
            c3a=unit(g_c3),
            sdf1_norm=np.hypot(g_s3[..., 0], g_s3[..., 1]),
            c3a_norm=np.hypot(g_c3[..., 0], g_c3[..., 1]),
            kinds=np.broadcast_to(self.kinds[:nc], (nb, nc)),
            moving=self.states[:, :nc] == MOVING,
            raw_mix=np.broadcast_to(self.raw_mix, (nb, nc)),
        )

    # ------------------------------------------------------------------ views

    @property
    def cell_positions(self) -> Array:
        """(B, N, 2) view of the NC cell centres."""
        return self.positions[:, : self.n_cells]

    def done(self) -> NDArray[np.bool_]:
        """(B,) every required cell has arrived."""
        return np.all((self.arrival_step >= 0) | ~self._required, axis=1)
