"""Run a policy in the world for many episodes and collect arrivals and trajectories.

Episodes run ``batch`` at a time in one batched :class:`~crestrl.world.World`; a world that
finishes is refilled with the next episode. Episode k always starts from
``episode_generators(seed, k)``, so results do not depend on the batch size.
:func:`simulate_cases` runs several such sets of episodes of one config (other policies,
other starts edits) together in one batched world, each as it would run alone.

Saved trajectories carry the Sdf1 field once and, on request (``c3a_every``), the shared C3a
field of their world at every ``c3a_every``-th frame, both on every ``field_stride``-th grid
node. Why subsample: the paper's 101 x 101 grid in float32 is 40 KB a frame, 61 MB for a
1500-step episode; every 2nd node (51 x 51, spacing 0.2, still 2.5 nodes per cell diameter)
and every 5th frame make that 3 MB, enough for videos and plots. Metrics never need the fields.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, fields
from typing import Literal

import numpy as np

from crestrl._numba_setup import use_simulator_threads
from crestrl.config import Config, with_paper_fields
from crestrl.errors import CrestrlError
from crestrl.io.trajectory import Trajectory
from crestrl.policies import Policy
from crestrl.seeding import episode_generators
from crestrl.world import Sensing, World, check_state

__all__ = [
    "DEFAULT_BATCH",
    "Case",
    "EpisodeResult",
    "SimulationResult",
    "simulate",
    "simulate_cases",
]

#: Worlds stepped together by :func:`simulate` unless told otherwise.
DEFAULT_BATCH = 64


@dataclass
class EpisodeResult:
    """One finished episode: arrival step of every NC cell (None = did not arrive), its length,
    whether it terminated, its trajectory when kept, and the height (y) of each cell's centre
    when it was counted arrived (None = did not arrive; ``World.arrival_y``).
    """

    arrival_steps: list[int | None]  # per NC cell
    steps: int
    terminated: bool
    trajectory: Trajectory | None = None
    arrival_heights: list[float | None] = field(default_factory=list)  # per NC cell


@dataclass
class SimulationResult:
    """The episodes of one :func:`simulate` call, in episode order, and its wall time."""

    episodes: list[EpisodeResult] = field(default_factory=list)
    wall_seconds: float = 0.0

    @property
    def arrival_steps(self) -> list[list[int | None]]:
        """Arrival steps per episode and NC cell (None = did not arrive)."""
        return [e.arrival_steps for e in self.episodes]

    def summary(self) -> dict[str, object]:
        """Reproducible statistics (no timings): same seed, same summary."""
        flat = [s for e in self.episodes for s in e.arrival_steps]
        arrived = [s for s in flat if s is not None]
        return {
            "episodes": len(self.episodes),
            "arrival_steps": self.arrival_steps,
            "mean_arrival_steps": float(np.mean(arrived)) if arrived else None,
            "median_arrival_steps": float(np.median(arrived)) if arrived else None,
            "std_arrival_steps": float(np.std(arrived, ddof=1)) if len(arrived) > 1 else None,
            "arrived_fraction": len(arrived) / len(flat) if flat else 0.0,
            "terminated_fraction": float(np.mean([e.terminated for e in self.episodes]))
            if self.episodes
            else 0.0,
            "episode_steps": [e.steps for e in self.episodes],
        }

    def timing(self) -> dict[str, float | None]:
        """Wall-clock figures; kept out of :meth:`summary` so that it is reproducible."""
        total_steps = sum(e.steps for e in self.episodes)
        return {
            "wall_seconds": self.wall_seconds,
            "steps_per_second": total_steps / self.wall_seconds if self.wall_seconds else None,
        }


class _Recorder:
    """Frames of world ``b`` of one episode; C3a every ``c3a_every``-th frame (0: never)."""

    def __init__(self, c3a_every: int = 0, field_stride: int = 1) -> None:
        self.frames: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []
        self.c3a_every = c3a_every
        self.stride = field_stride
        self.c3a: list[np.ndarray] = []
        self.c3a_frames: list[int] = []

    def _add_c3a(self, world: World, b: int) -> None:
        assert world.c3a is not None
        self.c3a.append(world.c3a[b, :: self.stride, :: self.stride].astype(np.float32))
        self.c3a_frames.append(len(self.frames) - 1)

    def add(self, world: World, b: int) -> None:
        self.frames.append(
            (world.positions[b].copy(), world.velocities[b].copy(), world.states[b].copy())
        )
        if self.c3a_every and (len(self.frames) - 1) % self.c3a_every == 0:
            self._add_c3a(world, b)

    def trajectory(self, world: World, b: int) -> Trajectory:
        """The trajectory so far; call before world ``b`` is reset (its C3a is read)."""
        last = len(self.frames) - 1
        if self.c3a_every and self.c3a_frames[-1] != last:
            # The final field is worth keeping whatever the period: it shows where it ended.
            self._add_c3a(world, b)
        s = self.stride
        return Trajectory(
            positions=np.stack([f[0] for f in self.frames]),
            velocities=np.stack([f[1] for f in self.frames]),
            states=np.stack([f[2] for f in self.frames]).astype(np.int8),
            kinds=world.kinds.astype(np.int8),
            diameters=world.diameters.copy(),
            steps=np.arange(len(self.frames), dtype=np.int64),
            dt=world.config.physics.dt,
            box=world.config.box.size,
            c3a=np.stack(self.c3a) if self.c3a else None,
            c3a_frames=np.array(self.c3a_frames, dtype=np.int64) if self.c3a else None,
            sdf1=world.sdf1[::s, ::s].astype(np.float32),
            field_spacing=world.config.grid.spacing * s,
        )


@dataclass(frozen=True)
class Case:
    """One set of episodes of :func:`simulate_cases`: a policy, how many episodes of which
    seed, and what to keep (the keyword arguments of :func:`simulate`)."""

    policy_factory: Callable[[World], Policy]
    episodes: int
    seed: int
    save_trajectories: int = 0
    batch: int = DEFAULT_BATCH
    first_episode: int = 0
    progress: Callable[[int, EpisodeResult], None] | None = None
    edit_start: Callable[[World, list[int]], None] | None = None


def simulate(
    config: Config,
    policy_factory: Callable[[World], Policy],
    episodes: int,
    seed: int,
    *,
    save_trajectories: int = 0,
    c3a_every: int = 0,
    field_stride: int = 2,
    batch: int = DEFAULT_BATCH,
    first_episode: int = 0,
    progress: Callable[[int, EpisodeResult], None] | None = None,
    edit_start: Callable[[World, list[int]], None] | None = None,
    c3a_fields: Literal["paper", "declared"] = "paper",
) -> SimulationResult:
    """Run ``episodes`` episodes (indices ``first_episode ..``) and return them in order.

    Every evaluation and every claim runs here, on the paper's C3a fields: a config that
    declares a cheap ``c3a.scheme`` (for training) is run with ``c3a.scheme = 'paper'`` unless
    ``c3a_fields = 'declared'``, which only the measurement of the cheap schemes asks for.

    Args:
        save_trajectories: keep the trajectory of the first this many episodes.
        c3a_every: store the shared C3a field in those trajectories at frames 0, k, 2k, ...
            and the last frame (``k = c3a_every``; 0: no C3a frames). Needs ``c3a.enabled``.
        field_stride: store the fields (Sdf1 always, C3a when asked) on every this-many-th
            grid node (see the module docstring).
        edit_start: called with the world and the worlds just reset, before their frame 0 is
            recorded (e.g. to remove cells from the same starts).
    """
    case = Case(
        policy_factory,
        episodes,
        seed,
        save_trajectories=save_trajectories,
        batch=batch,
        first_episode=first_episode,
        progress=progress,
        edit_start=edit_start,
    )
    return simulate_cases(
        config, [case], c3a_every=c3a_every, field_stride=field_stride, c3a_fields=c3a_fields
    )[0]


def _rows(s: Sensing, lo: int, hi: int) -> Sensing:
    """Worlds ``lo .. hi-1`` of a sensing."""
    return Sensing(**{f.name: getattr(s, f.name)[lo:hi] for f in fields(Sensing)})


def simulate_cases(
    config: Config,
    cases: Sequence[Case],
    *,
    c3a_every: int = 0,
    field_stride: int = 2,
    c3a_fields: Literal["paper", "declared"] = "paper",
) -> list[SimulationResult]:
    """Run several cases of one config together, as worlds of one batched world.

    Case ``c`` owns ``min(batch, episodes)`` consecutive worlds; its policy acts on exactly
    those (the same sensing arrays, of the same shape, as when it runs alone), its episode k
    starts from ``episode_generators(seed, first_episode + k)`` and a world it frees takes its
    next episode. Each world evolves on its own (every C3a field is its own job of the kernel),
    so every case gives the episodes :func:`simulate` gives it alone, bit for bit; running them
    together only lets the numba threads share the fields of all cases, one step for all.
    ``wall_seconds`` of each result is the time of the whole run. The simulator runs on
    ``train.sim_threads`` numba threads (0: ``crestrl._numba_setup.simulator_threads``).
    Other arguments as in :func:`simulate`.
    """
    if c3a_every < 0 or field_stride < 1:
        raise ValueError(
            f"need c3a_every >= 0 and field_stride >= 1, got {c3a_every}, {field_stride}"
        )
    if c3a_every and not config.c3a.enabled:
        raise CrestrlError(
            f"scenario {config.scenario.name!r} has no C3a field (c3a.enabled = false); "
            "there are no C3a frames to record"
        )
    if not cases:
        return []
    with use_simulator_threads(config.train.sim_threads, c3a=config.c3a.enabled):
        return _simulate_cases(config, list(cases), c3a_every, field_stride, c3a_fields)


def _simulate_cases(
    config: Config,
    cases: list[Case],
    c3a_every: int,
    field_stride: int,
    c3a_fields: Literal["paper", "declared"],
) -> list[SimulationResult]:
    sizes = [max(1, min(c.batch, c.episodes)) for c in cases]
    offsets = np.concatenate([[0], np.cumsum(sizes)]).astype(int).tolist()
    nb = offsets[-1]
    world = World(config if c3a_fields == "declared" else with_paper_fields(config), n_worlds=nb)
    # Only recorded C3a frames read the shared field here (the cells sense their own).
    world.keep_shared_c3a = c3a_every > 0
    policies = [c.policy_factory(world) for c in cases]
    slot_case = np.repeat(np.arange(len(cases)), sizes)
    results: list[dict[int, EpisodeResult]] = [{} for _ in cases]
    slot_episode = np.full(nb, -1, dtype=np.int64)
    recorders: dict[int, _Recorder] = {}
    next_episode = [0] * len(cases)
    total = sum(c.episodes for c in cases)
    t0 = time.perf_counter()

    def start(slots: list[int]) -> None:
        use, rngs = [], []
        for b in slots:
            ci = int(slot_case[b])
            case = cases[ci]
            if next_episode[ci] >= case.episodes:
                slot_episode[b] = -1
                continue
            k = next_episode[ci]
            next_episode[ci] += 1
            start_rng, policy_rng = episode_generators(case.seed, case.first_episode + k)
            slot_episode[b] = k
            use.append(b)
            rngs.append(start_rng)
            policies[ci].reset(b - offsets[ci], policy_rng)
        if use:
            world.reset(rngs, worlds=use)
            for ci, case in enumerate(cases):
                mine = [b for b in use if slot_case[b] == ci]
                if case.edit_start is not None and mine:
                    case.edit_start(world, mine)
            for b in use:
                if slot_episode[b] < cases[slot_case[b]].save_trajectories:
                    recorders[b] = _Recorder(c3a_every, field_stride)
                    recorders[b].add(world, b)

    def act(sensing: Sensing) -> np.ndarray:
        if len(cases) == 1:
            return np.asarray(policies[0].act(sensing))
        out = np.empty((nb, world.n_cells, 2))
        for ci, policy in enumerate(policies):
            lo, hi = offsets[ci], offsets[ci + 1]
            out[lo:hi] = policy.act(_rows(sensing, lo, hi))
        return out

    def episode_of(b: int) -> int:
        return cases[slot_case[b]].first_episode + int(slot_episode[b])

    start(list(range(nb)))
    sensing = world.sense()
    done = 0
    while done < total:
        out = world.step(act(sensing), sensing)
        check_state(world, episode_of)
        for b, recorder in recorders.items():
            if out.stepped[b]:
                recorder.add(world, b)
        finished = np.flatnonzero(out.terminated | out.truncated)
        for slot in finished.tolist():
            case = cases[slot_case[slot]]
            k = int(slot_episode[slot])
            steps = world.arrival_step[slot]
            rec = recorders.pop(slot, None)
            ep = EpisodeResult(
                arrival_steps=[int(s) if s >= 0 else None for s in steps],
                steps=int(world.step_count[slot]),
                terminated=bool(out.terminated[slot]),
                trajectory=rec.trajectory(world, slot) if rec is not None else None,
                arrival_heights=[
                    float(y) if s >= 0 else None
                    for s, y in zip(steps, world.arrival_y[slot], strict=True)
                ],
            )
            results[slot_case[slot]][k] = ep
            done += 1
            if case.progress is not None:
                case.progress(k, ep)
        if finished.size:
            start([int(b) for b in finished])
        sensing = world.sense()
    wall = time.perf_counter() - t0
    return [
        SimulationResult(episodes=[got[k] for k in range(c.episodes)], wall_seconds=wall)
        for c, got in zip(cases, results, strict=True)
    ]
