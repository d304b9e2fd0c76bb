"""Env steps per second of the RL interfaces, single and batched, on one core.

Rows (scenario, interface, worlds):

* ``single_leader``: the Gymnasium env (1 world), the Gymnasium vector env and BatchEnv
  (64 worlds each), and the bare ``World`` (64 worlds, no env layer) as the floor;
* ``leaders_coa`` (10 leaders, C3a with one others-only field per cell): the PettingZoo
  ParallelEnv (1 world), BatchEnv and the bare ``World`` (64 worlds).

An **env step** is one particle step of one world: a batched call over 64 worlds counts 64
env steps (one per world, not one per cell: a ``leaders_coa`` env step moves 10 agents).
Actions are uniform random angles drawn before timing, so the policy costs nothing; episodes
that end are auto-reset (batched) or reset inside the timed loop (single), which is included.
numba runs on one thread; torch is not involved. Each row is median / min / max over
``--repeats`` timed repeats (``time.perf_counter``) after one untimed warm-up repeat. Usage::

    python benchmarks/bench_envs.py [--quick] [--json bench_envs.json]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numba
import numpy as np

import crestrl  # noqa: F401  (registers the Gymnasium id)
from crestrl.config import load_config
from crestrl.envs import BatchEnv, SingleLeaderEnv, SingleLeaderVectorEnv, parallel_env
from crestrl.seeding import episode_generators
from crestrl.world import World

WORLDS = 64


def _gym_single(rng: np.random.Generator) -> Callable[[int], None]:
    env = SingleLeaderEnv("single_leader")
    env.reset(seed=0)

    def run(steps: int) -> None:
        actions = rng.uniform(-1, 1, size=(steps, 1)).astype(np.float32)
        for a in actions:
            _, _, terminated, truncated, _ = env.step(a)
            if terminated or truncated:
                env.reset()

    return run


def _gym_vector(rng: np.random.Generator) -> Callable[[int], None]:
    env = SingleLeaderVectorEnv(WORLDS, "single_leader")
    env.reset(seed=0)

    def run(steps: int) -> None:
        actions = rng.uniform(-1, 1, size=(steps, WORLDS, 1)).astype(np.float32)
        for a in actions:
            env.step(a)

    return run


def _batch(scenario: str, rng: np.random.Generator) -> Callable[[int], None]:
    env = BatchEnv(scenario, WORLDS, seed=0)
    env.reset()
    n = env.n_cells

    def run(steps: int) -> None:
        actions = rng.uniform(-1, 1, size=(steps, WORLDS, n, 1))
        for a in actions:
            env.step(a)

    return run


def _parallel(scenario: str, rng: np.random.Generator) -> Callable[[int], None]:
    env = parallel_env(scenario)
    env.reset(seed=0)

    def run(steps: int) -> None:
        actions = rng.uniform(-1, 1, size=(steps, len(env.possible_agents), 1))
        for a in actions:
            if not env.agents:
                env.reset()
            env.step(
                {name: a[i] for i, name in enumerate(env.possible_agents) if name in env.agents}
            )

    return run


def _world(scenario: str, rng: np.random.Generator) -> Callable[[int], None]:
    """The floor: World.step + sense with ready-made unit directions, no env layer."""
    world = World(load_config(scenario), WORLDS)
    world.reset([episode_generators(0, k)[0] for k in range(WORLDS)])
    n = world.n_cells

    def run(steps: int) -> None:
        psi = rng.uniform(0, 2 * np.pi, size=(steps, WORLDS, n))
        dirs = np.stack([np.cos(psi), np.sin(psi)], axis=-1)
        sensing = world.sense()
        for d in dirs:
            world.step(d, sensing)
            sensing = world.sense()
            if world.ended.any():
                ended = np.flatnonzero(world.ended)
                sensing = world.reset([np.random.default_rng(int(b)) for b in ended], worlds=ended)

    return run


def _measure(run: Callable[[int], None], steps: int, repeats: int, worlds: int) -> list[float]:
    run(max(1, steps // 4))  # warm-up: numba dispatch, sdf1 cache, first allocations
    rates = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        run(steps)
        rates.append(steps * worlds / (time.perf_counter() - t0))
    return rates


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="few short repeats (a smoke run)")
    parser.add_argument("--repeats", type=int, default=None, help="timed repeats per row")
    parser.add_argument("--json", type=Path, default=None, help="also write the rows here")
    args = parser.parse_args(argv)
    repeats = args.repeats or (3 if args.quick else 7)
    scale = 0.15 if args.quick else 1.0
    numba.set_num_threads(1)
    rng = np.random.default_rng(0)

    # (scenario, interface, worlds, builder, calls per repeat)
    cases: list[tuple[str, str, int, Callable[[], Callable[[int], None]], int]] = [
        ("single_leader", "gymnasium Env", 1, lambda: _gym_single(rng), 4000),
        ("single_leader", "gymnasium VectorEnv", WORLDS, lambda: _gym_vector(rng), 2000),
        ("single_leader", "BatchEnv", WORLDS, lambda: _batch("single_leader", rng), 2000),
        ("single_leader", "World (no env)", WORLDS, lambda: _world("single_leader", rng), 2000),
        ("leaders_coa", "pettingzoo ParallelEnv", 1, lambda: _parallel("leaders_coa", rng), 200),
        ("leaders_coa", "BatchEnv", WORLDS, lambda: _batch("leaders_coa", rng), 8),
        ("leaders_coa", "World (no env)", WORLDS, lambda: _world("leaders_coa", rng), 8),
    ]
    print(
        f"numpy {np.__version__}, numba {numba.__version__} ({numba.get_num_threads()} thread), "
        f"{platform.processor() or platform.machine()}, {os.cpu_count()} cpus; "
        f"{repeats} repeats; env steps/s = world steps/s (x worlds for batched rows)"
    )
    print(
        f"{'scenario':<14} {'interface':<24} {'worlds':>6} {'median':>10} {'min':>10} {'max':>10}"
    )
    rows: list[dict[str, Any]] = []
    for scenario, api, worlds, build, calls in cases:
        steps = max(2, round(calls * scale))
        rates = _measure(build(), steps, repeats, worlds)
        row = {
            "scenario": scenario,
            "interface": api,
            "worlds": worlds,
            "calls_per_repeat": steps,
            "repeats": repeats,
            "median_steps_per_s": statistics.median(rates),
            "min_steps_per_s": min(rates),
            "max_steps_per_s": max(rates),
        }
        rows.append(row)
        print(
            f"{scenario:<14} {api:<24} {worlds:>6} {row['median_steps_per_s']:>10.0f} "
            f"{row['min_steps_per_s']:>10.0f} {row['max_steps_per_s']:>10.0f}",
            flush=True,
        )
    if args.json is not None:
        meta = {
            "numpy": np.__version__,
            "numba": numba.__version__,
            "numba_threads": numba.get_num_threads(),
            "cpus": os.cpu_count(),
            "quick": args.quick,
            "unit": "env steps per second (one world step = one env step)",
        }
        args.json.write_text(json.dumps({"meta": meta, "rows": rows}, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
