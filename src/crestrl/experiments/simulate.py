"""Run a policy in the world for many episodes and collect arrivals and trajectories.

Episodes run ``batch`` at a time in one batched :class:`~crestrl.world.World`; a world that
finishes is refilled with the next episode. Episode k always starts from
``episode_generators(seed, k)``, so results do not depend on the batch size.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from crestrl.config import Config
from crestrl.io.trajectory import Trajectory
from crestrl.policies import Policy
from crestrl.seeding import episode_generators
from crestrl.world import World

__all__ = ["EpisodeResult", "SimulationResult", "simulate"]


@dataclass
class EpisodeResult:
    arrival_steps: list[int | None]  # per NC cell
    steps: int
    terminated: bool
    trajectory: Trajectory | None = None


@dataclass
class SimulationResult:
    episodes: list[EpisodeResult] = field(default_factory=list)
    wall_seconds: float = 0.0

    @property
    def arrival_steps(self) -> list[list[int | None]]:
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
    def __init__(self) -> None:
        self.frames: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []

    def add(self, world: World, b: int) -> None:
        self.frames.append(
            (world.positions[b].copy(), world.velocities[b].copy(), world.states[b].copy())
        )

    def trajectory(self, world: World) -> Trajectory:
        return Trajectory(
            positions=np.stack([f[0] for f in self.frames]),
            velocities=np.stack([f[1] for f in self.frames]),
            states=np.stack([f[2] for f in self.frames]).astype(np.int8),
            kinds=world.kinds.astype(np.int8),
            diameters=world.diameters.copy(),
            steps=np.arange(len(self.frames), dtype=np.int64),
            dt=world.config.physics.dt,
            box=world.config.box.size,
        )


def simulate(
    config: Config,
    policy_factory: Callable[[World], Policy],
    episodes: int,
    seed: int,
    *,
    save_trajectories: int = 0,
    batch: int = 64,
    first_episode: int = 0,
    progress: Callable[[int, EpisodeResult], None] | None = None,
) -> SimulationResult:
    """Run ``episodes`` episodes (indices ``first_episode ..``) and return them in order."""
    nb = max(1, min(batch, episodes))
    world = World(config, n_worlds=nb)
    policy = policy_factory(world)
    results: dict[int, EpisodeResult] = {}
    slot_episode = np.full(nb, -1, dtype=np.int64)
    recorders: dict[int, _Recorder] = {}
    next_episode = 0
    t0 = time.perf_counter()

    def start(slots: list[int]) -> None:
        nonlocal next_episode
        use, rngs = [], []
        for b in slots:
            if next_episode >= episodes:
                slot_episode[b] = -1
                continue
            k = next_episode
            next_episode += 1
            start_rng, policy_rng = episode_generators(seed, first_episode + k)
            slot_episode[b] = k
            use.append(b)
            rngs.append(start_rng)
            policy.reset(b, policy_rng)
        if use:
            world.reset(rngs, worlds=use)
            for b in use:
                if slot_episode[b] < save_trajectories:
                    recorders[b] = _Recorder()
                    recorders[b].add(world, b)

    start(list(range(nb)))
    sensing = world.sense()
    while len(results) < episodes:
        out = world.step(policy.act(sensing), sensing)
        for b, recorder in recorders.items():
            if out.stepped[b]:
                recorder.add(world, b)
        finished = np.flatnonzero(out.terminated | out.truncated)
        for slot in finished.tolist():
            k = int(slot_episode[slot])
            steps = world.arrival_step[slot]
            done = recorders.pop(slot, None)
            ep = EpisodeResult(
                arrival_steps=[int(s) if s >= 0 else None for s in steps],
                steps=int(world.step_count[slot]),
                terminated=bool(out.terminated[slot]),
                trajectory=done.trajectory(world) if done is not None else None,
            )
            results[k] = ep
            if progress is not None:
                progress(k, ep)
        if finished.size:
            start([int(b) for b in finished])
        sensing = world.sense()
    return SimulationResult(
        episodes=[results[k] for k in range(episodes)], wall_seconds=time.perf_counter() - t0
    )
