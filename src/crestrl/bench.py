"""``crestrl bench``: performance measured side by side, written as ``bench.json`` and ``bench.md``.

Sections (each can be selected on its own with ``--only``):

* ``diffusion``: one C3a particle step, 100 FTCS substeps of eq. 9 on 101 x 101 nodes with 10
  held sources: the NumPy reference against the compiled kernel, float64 and float32, on one
  thread; and ``diffuse_batch`` over 64 worlds on all numba threads, per world and as a ratio
  to the single-world cost.
* ``envs``: env steps per second of ``single_leader``, ``leaders_coa`` and
  ``leaders_followers`` through the single env (Gymnasium for the one-cell task, PettingZoo
  otherwise) and through :class:`~crestrl.envs.BatchEnv`; numba on one thread. Its
  ``threading_layer`` part times the compiled batched kernels under numba's default threading
  layer (GNU OpenMP where TBB is missing) and under the fork-safe layer crestrl now asks for
  (``crestrl._numba_setup.configure_threading``), one fresh process per sample, and
  checks that a process forked after the kernels ran survives.
* ``train``: training steps per second of crestrl's DDPG loop against Stable-Baselines3 DDPG
  (one env step plus one update of batch 64 on 64-128-64 networks, one torch thread); SB3 is
  the optional ``bench`` extra, and without it the comparison is recorded as skipped.
* ``scaling``: the cost of a world step (contact forces, no C3a) for 1 to 500 cells with a
  least-squares fit of log(cost) against log(N) over N >= 10, and the C3a step for grids of
  51, 101 and 201 nodes a side.
* ``video``: frames per second of the NumPy video renderer (:mod:`crestrl.drawing.video`)
  on a synthetic 3.3-sized episode, drawing alone (C3a and Sdf1 heat maps) and drawing with MP4
  and GIF encoding, against the matplotlib renderer of the environments
  (:mod:`crestrl.drawing.render`); needs the ``video`` extra, and is recorded as skipped
  without it.
* ``collective``: world steps per second of ``leaders_coa`` and ``leaders_followers`` training
  (the scenario's DDPG set-up, updates included, one torch thread) on the paper's C3a fields
  against each cheap scheme (``c3a.scheme``, docs/model.md 2.18), on one numba thread and the
  declared training set-up also on every numba thread, set-ups alternating; and the angle
  between the C3a directions sensed on each cheap scheme and on the paper's fields along
  recorded agent-based trajectories. ``collective_train_speedup`` is leaders_followers, paper
  fields on one thread / the declared training set-up (``TRAINING_SETUP``, every numba
  thread), ``collective_train_speedup_one_thread`` the same set-up on one thread, and
  ``c3a_direction_error_deg`` its mean angle. The section also runs
  ``bench_cores``: training on one against two simulator threads, and 3.3 evaluation one
  episode at a time against batched.

Every row is the median, minimum and maximum over repeated samples. Every comparison is a
ratio taken pair by pair from samples measured in alternation (A B A B ...), so that the
drifts of a shared machine hit both sides; its median, minimum and maximum are reported. The
test suite holds no timed tests: performance claims come from here.
"""

from __future__ import annotations

import contextlib
import importlib.metadata
import math
import os
import platform
import statistics
import sys
import tempfile
import time
import warnings
from collections.abc import Callable, Iterator, Sequence
from dataclasses import asdict, dataclass
from functools import partial
from pathlib import Path
from typing import Any

import numba
import numpy as np

from crestrl import __version__
from crestrl.errors import CrestrlError
from crestrl.experiments.metadata import cpu_name

__all__ = [
    "LEVELS",
    "SECTIONS",
    "TRAIN_SETTINGS",
    "BenchSettings",
    "render_markdown",
    "run_bench",
    "write_bench",
]

#: The parts of ``crestrl bench``, in the order they run (``--only SECTION``).
SECTIONS = ("diffusion", "envs", "train", "scaling", "video", "collective")

# The crestrl side of the training comparison: single_leader with the settings SB3 runs with
# (same networks from the scenario, batch 64, one update per env step, one world, no held
# decisions). Extend this list to benchmark another learner configuration.
#: ``--set`` overrides of the crestrl side of the training comparison with Stable-Baselines3.
TRAIN_SETTINGS = [
    "leader_agent.action=direction",
    "leader_agent.batch_size=64",
    "leader_agent.updates_per_step=1",
    "leader_agent.memory_size=100000",
    "leader_agent.learning_starts=1000",
    "leader_agent.gamma=0.99",
    "leader_agent.noise=gaussian_angle",
    "train.n_worlds=1",
    "train.action_repeat=1",
    "train.episode_max_steps=400",
    "train.total_env_steps=100000000",
    "train.log_every=100000000",
    "train.checkpoint_every=100000000",
]

#: Learner backends timed against SB3; the first one gives ``train_speedup_vs_sb3``.
TRAIN_BACKENDS = ("numba", "torch")

# Stable-Baselines3 DDPG with the same task, networks and update schedule.
SB3_SETTINGS: dict[str, Any] = {
    "env": "crestrl/SingleLeader-v0 (action='direction', max_steps=400)",
    "learning_rate": 1e-4,
    "buffer_size": 100_000,
    "learning_starts": 1000,
    "batch_size": 64,
    "tau": 0.005,
    "gamma": 0.99,
    "train_freq": 1,
    "gradient_steps": 1,
    "net_arch": [64, 128, 64],
    "device": "cpu",
}

# The scaling section's world: single_leader in a 25 x 25 box (500 cells of diameter 0.5 fill
# 16 % of it), the placode in a corner, arrived cells frozen in place so the cell count stays
# fixed, random directions drawn before timing.
SCALING_OVERRIDES = [
    "box.size=25",
    "placodes.positions=[[1.0, 1.0]]",
    "arrival.rule=stay",
    "episode.max_steps=10000000",  # the maximum (MAX_EPISODE_STEPS)
]

C3A_SUBSTEPS = 100  # one particle step of dt = 0.1 in substeps of 0.001
C3A_SOURCES = 10
C3A_RADIUS = 0.25


@dataclass(frozen=True)
class BenchSettings:
    """How long each section measures. ``LEVELS`` holds the named sets.

    Attributes:
        level: the set's name.
        repeats: timing samples (rounds of alternating measurements) for diffusion and scaling.
        diffusion_calls: compiled single-world calls averaged in one diffusion sample.
        batch_worlds: worlds of the batched diffusion rows.
        env_repeats: timing samples per env row (after one untimed warm-up).
        env_steps: calls per env sample, per (scenario, interface) as ``"scenario/kind"``.
        env_worlds: worlds of the BatchEnv rows, per scenario.
        train_steps: training steps per training sample.
        train_repeats: training samples (pairs when SB3 is installed).
        scaling_cells: cell counts of the world-step scaling rows.
        scaling_fit_from: smallest cell count used in the exponent fit.
        scaling_steps: world steps per scaling sample.
        grid_sizes: nodes a side of the C3a grid-size rows.
        video_frames: frames of the synthetic episode drawn per video sample.
        video_repeats: samples per video row.
        collective_steps: training steps (one env step of every world) per collective sample.
        collective_repeats: collective samples per training set-up.
        collective_worlds: worlds of the collective training rows (0 = the scenario's).
        collective_record: (episodes, steps) of the agent-based trajectories the sensed
            directions are compared along.
    """

    level: str
    repeats: int
    diffusion_calls: int
    batch_worlds: int
    env_repeats: int
    env_steps: dict[str, int]
    env_worlds: dict[str, int]
    train_steps: int
    train_repeats: int
    scaling_cells: tuple[int, ...]
    scaling_fit_from: int
    scaling_steps: int
    grid_sizes: tuple[int, ...]
    layer_rounds: int = 5
    layer_steps: int = 400
    layer_calls: int = 5
    video_frames: int = 600
    video_repeats: int = 3
    collective_steps: int = 20
    collective_repeats: int = 5
    collective_worlds: int = 0
    collective_record: tuple[int, int] = (4, 300)


def _env_steps(single_leader: tuple[int, int], coa: tuple[int, int], lf: tuple[int, int]) -> Any:
    return {
        "single_leader/single": single_leader[0],
        "single_leader/batch": single_leader[1],
        "leaders_coa/single": coa[0],
        "leaders_coa/batch": coa[1],
        "leaders_followers/single": lf[0],
        "leaders_followers/batch": lf[1],
    }


#: Sample counts and sizes of a full run and of ``--quick`` (and the test suite's smoke run).
LEVELS: dict[str, BenchSettings] = {
    "full": BenchSettings(
        level="full",
        repeats=40,
        diffusion_calls=10,
        batch_worlds=64,
        env_repeats=7,
        env_steps=_env_steps((4000, 2000), (200, 8), (100, 4)),
        env_worlds={"single_leader": 64, "leaders_coa": 64, "leaders_followers": 64},
        train_steps=2000,
        train_repeats=5,
        scaling_cells=(1, 10, 50, 200, 500),
        scaling_fit_from=10,
        scaling_steps=400,
        grid_sizes=(51, 101, 201),
    ),
    "quick": BenchSettings(
        level="quick",
        repeats=15,
        diffusion_calls=5,
        batch_worlds=64,
        env_repeats=5,
        env_steps=_env_steps((2000, 1000), (60, 4), (30, 2)),
        env_worlds={"single_leader": 64, "leaders_coa": 32, "leaders_followers": 32},
        train_steps=500,
        train_repeats=5,
        scaling_cells=(1, 10, 50, 200, 500),
        scaling_fit_from=10,
        scaling_steps=200,
        grid_sizes=(51, 101, 201),
        video_frames=300,
        video_repeats=2,
        collective_steps=10,
        collective_repeats=3,
        collective_record=(2, 200),
    ),
    # Hidden (for the test suite): every code path, a few samples each.
    "smoke": BenchSettings(
        level="smoke",
        repeats=2,
        diffusion_calls=1,
        batch_worlds=4,
        env_repeats=2,
        env_steps=_env_steps((20, 5), (2, 1), (2, 1)),
        env_worlds={"single_leader": 4, "leaders_coa": 2, "leaders_followers": 2},
        train_steps=20,
        train_repeats=2,
        scaling_cells=(1, 10, 50, 200, 500),
        scaling_fit_from=10,
        scaling_steps=5,
        grid_sizes=(51, 101, 201),
        layer_rounds=1,
        layer_steps=5,
        layer_calls=1,
        video_frames=10,
        video_repeats=2,
        collective_steps=2,
        collective_repeats=2,
        collective_worlds=2,
        collective_record=(1, 3),
    ),
}

Progress = Callable[[str], None]


# ------------------------------------------------------------------------------ statistics


def _stats(samples: Sequence[float]) -> dict[str, Any]:
    return {
        "median": statistics.median(samples),
        "min": min(samples),
        "max": max(samples),
        "samples": len(samples),
    }


def _row(name: str, unit: str, samples: Sequence[float], **extra: Any) -> dict[str, Any]:
    return {"name": name, "unit": unit, **_stats(samples), **extra}


def _ratio(name: str, numer: Sequence[float], denom: Sequence[float]) -> dict[str, Any]:
    """Pairwise ratios ``numer[k] / denom[k]`` of samples taken in alternation."""
    return {"name": name, **_stats([a / b for a, b in zip(numer, denom, strict=True)])}


def _skipped(reason: str) -> dict[str, Any]:
    return {"status": "skipped", "reason": reason}


def _measured(
    case: str, rows: list[dict[str, Any]], ratios: list[dict[str, Any]], **summary: Any
) -> dict[str, Any]:
    """A section's result: what was timed, its rows and ratios, and its summary keys."""
    return {"status": "ok", "case": case, "rows": rows, "ratios": ratios, "summary": summary}


@contextlib.contextmanager
def _numba_threads(n: int) -> Iterator[None]:
    before = numba.get_num_threads()
    numba.set_num_threads(max(1, min(n, numba.config.NUMBA_NUM_THREADS)))  # type: ignore[attr-defined]
    try:
        yield
    finally:
        numba.set_num_threads(before)


def _all_threads() -> int:
    return int(numba.config.NUMBA_NUM_THREADS)  # type: ignore[attr-defined]


# ------------------------------------------------------------------------------ diffusion


def _c3a_case(n: int, seed: int = 0, worlds: int = 0) -> tuple[Any, float, Any, Any, Any]:
    """A field of ``n x n`` nodes (spacing 0.1) with 10 held sources; and a batch of worlds."""
    from crestrl.fields import Grid, check_stability

    grid = Grid(round((n - 1) * 0.1, 9), 0.1)
    r = check_stability(1.0, 0.001, grid.spacing, name="c3a")
    rng = np.random.default_rng(seed)
    size = grid.size
    held = grid.source_table(rng.uniform(0.1 * size, 0.9 * size, (C3A_SOURCES, 2)), C3A_RADIUS)
    start = rng.random(grid.shape)
    rows = [
        grid.source_table(rng.uniform(0.1 * size, 0.9 * size, (C3A_SOURCES, 2)), C3A_RADIUS)
        for _ in range(worlds)
    ]
    table = np.full((worlds, max([1, *(t.size for t in rows)])), -1, dtype=np.int64)
    for w, t in enumerate(rows):
        table[w, : t.size] = t.ravel()
    return grid, r, held.ravel(), start, table


def _time(fn: Callable[[], object], number: int = 1) -> float:
    """Seconds per call of ``fn``, averaged over ``number`` consecutive calls."""
    t0 = time.perf_counter()
    for _ in range(number):
        fn()
    return (time.perf_counter() - t0) / number


def bench_diffusion(s: BenchSettings, progress: Progress) -> dict[str, Any]:
    """The C3a step: reference vs compiled, float64 and float32, single and batched."""
    from crestrl.fields import diffuse, diffuse_batch, diffuse_reference

    _, r, held, start, table = _c3a_case(101, worlds=s.batch_worlds)
    threads = _all_threads()
    dtypes = (np.float64, np.float32)
    fields = {dt: start.astype(dt) for dt in dtypes}
    stacks = {dt: np.repeat(start[None], s.batch_worlds, axis=0).astype(dt) for dt in dtypes}

    def ref(dt: Any) -> None:
        diffuse_reference(fields[dt], held, 1.0, r, 0.0, "zero_flux", C3A_SUBSTEPS)

    def one(dt: Any) -> None:
        diffuse(fields[dt], held, 1.0, r, 0.0, False, C3A_SUBSTEPS)

    def batch(dt: Any) -> None:
        diffuse_batch(stacks[dt], table, 1.0, r, 0.0, False, C3A_SUBSTEPS)

    for dt in dtypes:  # compile, fill caches
        ref(dt)
        with _numba_threads(1):
            one(dt)
        with _numba_threads(threads):
            batch(dt)
    t: dict[str, list[float]] = {f"{k}{b}": [] for k in ("ref", "one", "batch") for b in (64, 32)}
    for k in range(s.repeats):
        progress(f"diffusion: round {k + 1}/{s.repeats}")
        for dt in dtypes:
            bits = np.dtype(dt).itemsize * 8
            # Alternating, within one round: reference, compiled, batched.
            t[f"ref{bits}"].append(1e3 * _time(partial(ref, dt)))
            with _numba_threads(1):
                t[f"one{bits}"].append(1e3 * _time(partial(one, dt), s.diffusion_calls))
            with _numba_threads(threads):
                t[f"batch{bits}"].append(1e3 * _time(partial(batch, dt)) / s.batch_worlds)
    rows = []
    ratios = []
    for dt in dtypes:
        name = np.dtype(dt).name
        bits = np.dtype(dt).itemsize * 8
        rows.append(_row(f"NumPy reference, {name}", "ms", t[f"ref{bits}"], threads=1))
        rows.append(_row(f"compiled, {name}, one thread", "ms", t[f"one{bits}"], threads=1))
        rows.append(
            _row(
                f"compiled, {name}, {s.batch_worlds} worlds batched, per world",
                "ms",
                t[f"batch{bits}"],
                threads=threads,
            )
        )
        ratios.append(
            _ratio(f"speedup {name} (reference / compiled)", t[f"ref{bits}"], t[f"one{bits}"])
        )
        ratios.append(
            _ratio(
                f"batched per-world cost / single-world cost, {name} ({threads} threads)",
                t[f"batch{bits}"],
                t[f"one{bits}"],
            )
        )
    return _measured(
        f"{C3A_SUBSTEPS} FTCS substeps on 101 x 101 nodes, {C3A_SOURCES} held sources "
        f"of radius {C3A_RADIUS}, zero-flux walls, r = {r:g}",
        rows,
        ratios,
        diffusion_speedup_f64=ratios[0]["median"],
        diffusion_speedup_f32=ratios[2]["median"],
        c3a_step_ms_f64=rows[1]["median"],
        c3a_step_ms_f32=rows[4]["median"],
        batched_per_world_ratio=ratios[1]["median"],
        batched_per_world_ratio_f32=ratios[3]["median"],
    )


# ------------------------------------------------------------------------------ envs

Runner = Callable[[int], float]  # run n calls (actions drawn first), return seconds timed


def _gym_runner(rng: np.random.Generator) -> tuple[Runner, int]:
    from gymnasium import spaces

    from crestrl.envs import SingleLeaderEnv

    env = SingleLeaderEnv("single_leader")
    env.reset(seed=0)
    space = env.action_space
    assert isinstance(space, spaces.Box)
    low = np.asarray(space.low, dtype=np.float64)
    high = np.asarray(space.high, dtype=np.float64)

    def run(n: int) -> float:
        actions = rng.uniform(low, high, size=(n, *space.shape)).astype(np.float32)
        t0 = time.perf_counter()
        for a in actions:
            _, _, terminated, truncated, _ = env.step(a)
            if terminated or truncated:
                env.reset()
        return time.perf_counter() - t0

    return run, 1


def _parallel_runner(scenario: str, rng: np.random.Generator) -> tuple[Runner, int]:
    from crestrl.envs import parallel_env

    env = parallel_env(scenario)
    env.reset(seed=0)
    names = list(env.possible_agents)
    shape = env.action_space(names[0]).shape

    def run(n: int) -> float:
        actions = rng.uniform(-1.0, 1.0, size=(n, len(names), *shape)).astype(np.float32)
        t0 = time.perf_counter()
        for a in actions:
            if not env.agents:
                env.reset()
            live = set(env.agents)
            env.step({name: a[i] for i, name in enumerate(names) if name in live})
        return time.perf_counter() - t0

    return run, 1


def _batch_runner(scenario: str, worlds: int, rng: np.random.Generator) -> tuple[Runner, int]:
    from crestrl.envs import BatchEnv

    env = BatchEnv(scenario, worlds, seed=0, keep_finished=False)
    env.reset()
    shape = (worlds, env.n_cells, env.action_dim)

    def run(n: int) -> float:
        actions = rng.uniform(-1.0, 1.0, size=(n, *shape))
        t0 = time.perf_counter()
        for a in actions:
            env.step(a)
        return time.perf_counter() - t0

    return run, worlds


ENV_SCENARIOS = ("single_leader", "leaders_coa", "leaders_followers")


def bench_envs(s: BenchSettings, progress: Progress) -> dict[str, Any]:
    """Env steps per second, single env against BatchEnv, in alternation per scenario."""
    import crestrl.envs  # noqa: F401  (registers the Gymnasium id)

    rows: list[dict[str, Any]] = []
    ratios: list[dict[str, Any]] = []
    summary: dict[str, dict[str, float]] = {}
    rng = np.random.default_rng(0)
    with _numba_threads(1):
        for scenario in ENV_SCENARIOS:
            if scenario == "single_leader":
                single, w1 = _gym_runner(rng)
                single_name = "Gymnasium Env"
            else:
                single, w1 = _parallel_runner(scenario, rng)
                single_name = "PettingZoo ParallelEnv"
            worlds = s.env_worlds[scenario]
            batch, wb = _batch_runner(scenario, worlds, rng)
            n1 = s.env_steps[f"{scenario}/single"]
            nb = s.env_steps[f"{scenario}/batch"]
            single(max(1, n1 // 4))  # warm-up: numba dispatch, Sdf1 cache, first allocations
            batch(max(1, nb // 4))
            a: list[float] = []
            b: list[float] = []
            for k in range(s.env_repeats):
                progress(f"envs: {scenario} {k + 1}/{s.env_repeats}")
                a.append(n1 * w1 / single(n1))
                b.append(nb * wb / batch(nb))
            rows.append(
                _row(
                    f"{scenario}, {single_name}, 1 world",
                    "env steps/s",
                    a,
                    scenario=scenario,
                    interface=single_name,
                    worlds=1,
                    calls_per_sample=n1,
                )
            )
            rows.append(
                _row(
                    f"{scenario}, BatchEnv, {worlds} worlds",
                    "env steps/s",
                    b,
                    scenario=scenario,
                    interface="BatchEnv",
                    worlds=worlds,
                    calls_per_sample=nb,
                )
            )
            ratios.append(_ratio(f"{scenario}: BatchEnv / {single_name} (env steps/s)", b, a))
            summary[scenario] = {
                single_name: statistics.median(a),
                "BatchEnv": statistics.median(b),
            }
    layer = bench_threading_layer(s, progress)
    layer_cost = layer.pop("summary", {}).get("forksafe_layer_cost")
    return {
        "status": "ok",
        "threading_layer": layer,
        "unit": "env steps per second: one particle step of one world (a batched call over W "
        "worlds counts W); random actions drawn before timing; ended episodes are reset inside "
        "the timed loop; numba on one thread",
        "rows": rows,
        "ratios": ratios,
        "summary": {
            "env_steps_per_second": summary,
            "forksafe_layer_cost": layer_cost,
        },
    }


# ------------------------------------------------------------------------------ threading layer

#: numba's own choice (what crestrl used before) against the one crestrl asks for now.
THREADING_LAYERS = ("default", "forksafe")

# Run in a fresh process per sample: numba fixes its threading layer at the first parallel
# kernel. Prints one JSON line: the layer, seconds per BatchEnv step and per batched C3a step
# for each thread count, and whether a child forked after those kernels ran exited cleanly.
_LAYER_PROBE = """
import json, os, sys, time
import numpy as np
import crestrl, numba
from crestrl.envs import BatchEnv
from crestrl.bench import C3A_SUBSTEPS, _c3a_case
from crestrl.fields import diffuse_batch
steps, calls, worlds = (int(x) for x in sys.argv[1:4])
env = BatchEnv("single_leader", worlds, seed=0, keep_finished=False, action="direction")
env.reset()
acts = np.random.default_rng(0).normal(size=(steps, worlds, 1, 2))
_, r, _, field, table = _c3a_case(101, worlds=worlds)
stack = np.repeat(field[None], worlds, axis=0)
out = {"layer": None, "env": {}, "c3a": {}}
for t in sorted({1, numba.config.NUMBA_NUM_THREADS}):
    numba.set_num_threads(t)
    env.step(acts[0])
    diffuse_batch(stack, table, 1.0, r, 0.0, False, C3A_SUBSTEPS)
    t0 = time.perf_counter()
    for a in acts:
        env.step(a)
    out["env"][t] = (time.perf_counter() - t0) / steps
    t0 = time.perf_counter()
    for _ in range(calls):
        diffuse_batch(stack, table, 1.0, r, 0.0, False, C3A_SUBSTEPS)
    out["c3a"][t] = (time.perf_counter() - t0) / calls
out["layer"] = numba.threading_layer()
sys.stdout.flush()
pid = os.fork()
if pid == 0:
    env.step(acts[0])
    os._exit(0)
_, status = os.waitpid(pid, 0)
out["fork_ok"] = os.WIFEXITED(status) and os.WEXITSTATUS(status) == 0
print(json.dumps(out))
"""


def bench_threading_layer(s: BenchSettings, progress: Progress) -> dict[str, Any]:
    """numba's default threading layer against the fork-safe one, in alternating processes."""
    import json
    import subprocess

    if not hasattr(os, "fork"):
        return _skipped("os.fork is not available on this platform")
    samples: dict[str, list[dict[str, Any]]] = {layer: [] for layer in THREADING_LAYERS}
    args = [str(s.layer_steps), str(s.layer_calls), str(s.batch_worlds)]
    for k in range(s.layer_rounds):
        for layer in THREADING_LAYERS:
            progress(f"envs: threading layer {layer} {k + 1}/{s.layer_rounds}")
            env = {**os.environ, "NUMBA_THREADING_LAYER": layer}
            done = subprocess.run(
                [sys.executable, "-c", _LAYER_PROBE, *args],
                env=env,
                capture_output=True,
                text=True,
                check=False,
            )
            if done.returncode != 0:
                tail = (done.stderr.strip().splitlines() or ["no output"])[-1]
                return _skipped(f"the {layer!r} probe failed: {tail}")
            samples[layer].append(json.loads(done.stdout.strip().splitlines()[-1]))
    names = {layer: samples[layer][0]["layer"] for layer in THREADING_LAYERS}
    rows: list[dict[str, Any]] = []
    ratios: list[dict[str, Any]] = []
    cost: dict[str, float] = {}
    threads = sorted(samples[THREADING_LAYERS[0]][0]["env"], key=int)
    for kind, what, scale in (
        ("env", f"BatchEnv step, single_leader, {s.batch_worlds} worlds", 1e3),
        ("c3a", f"batched C3a step ({C3A_SUBSTEPS} substeps), {s.batch_worlds} worlds", 1e3),
    ):
        for t in threads:
            series = {
                layer: [scale * x[kind][t] for x in samples[layer]] for layer in THREADING_LAYERS
            }
            for layer in THREADING_LAYERS:
                rows.append(
                    _row(f"{what}, {t} thread(s), {layer} ({names[layer]})", "ms", series[layer])
                )
            ratio = _ratio(
                f"{what}, {t} thread(s): {THREADING_LAYERS[1]} / {THREADING_LAYERS[0]} (time)",
                series[THREADING_LAYERS[1]],
                series[THREADING_LAYERS[0]],
            )
            ratios.append(ratio)
            cost[f"{kind}, {t} thread(s)"] = ratio["median"]
    return {
        "status": "ok",
        "unit": f"milliseconds per call, each sample a fresh process with NUMBA_THREADING_LAYER "
        f"set ({', '.join(f'{k} = {v}' for k, v in names.items())}), layers alternating",
        "layers": names,
        "fork_after_step_ok": {
            layer: all(x["fork_ok"] for x in samples[layer]) for layer in THREADING_LAYERS
        },
        "rows": rows,
        "ratios": ratios,
        "summary": {"forksafe_layer_cost": cost},
    }


# ------------------------------------------------------------------------------ training


def _sb3_missing() -> str | None:
    """Why the SB3 comparison cannot run, or None."""
    try:
        import stable_baselines3  # noqa: F401
    except ImportError:
        return (
            "stable-baselines3 is not installed (the optional 'bench' extra: "
            "pip install -c constraints.txt -e '.[bench]')"
        )
    return None


def _crestrl_runner(workdir: Path, settings: Sequence[str]) -> Callable[[int], float]:
    from crestrl.config import load_config
    from crestrl.training.trainer import Trainer

    cfg = load_config("single_leader", list(settings))
    workdir.mkdir(parents=True, exist_ok=True)
    trainer = Trainer(cfg, workdir)
    while not trainer.agents["leader"].ready:  # past learning_starts
        trainer.step()

    def run(n: int) -> float:
        t0 = time.perf_counter()
        for _ in range(n):
            trainer.step()
        return time.perf_counter() - t0

    return run


def _sb3_runner() -> Callable[[int], float]:
    import gymnasium as gym
    from stable_baselines3 import DDPG

    import crestrl.envs  # noqa: F401  (registers the env)

    env = gym.make("crestrl/SingleLeader-v0", action="direction", max_steps=400)
    kw = {k: v for k, v in SB3_SETTINGS.items() if k not in ("env", "net_arch")}
    model = DDPG(
        "MlpPolicy",
        env,
        policy_kwargs={"net_arch": list(SB3_SETTINGS["net_arch"])},
        seed=0,
        verbose=0,
        **kw,
    )
    model.learn(total_timesteps=int(SB3_SETTINGS["learning_starts"]) + 1)

    def run(n: int) -> float:
        t0 = time.perf_counter()
        model.learn(total_timesteps=n, reset_num_timesteps=False)
        return time.perf_counter() - t0

    return run


def bench_train(s: BenchSettings, progress: Progress) -> dict[str, Any]:
    """Training steps per second, crestrl against SB3 DDPG, in alternation."""
    try:
        import torch
    except ImportError:
        reason = "torch is not installed (the 'train' extra)"
        return {**_skipped(reason), "summary": {"train_speedup_vs_sb3": None}}
    missing = _sb3_missing()
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        with (
            _numba_threads(1),
            tempfile.TemporaryDirectory(prefix="crestrl-bench-") as tmp,
            warnings.catch_warnings(),
        ):
            warnings.simplefilter("ignore")  # SB3 / Gymnasium advice about the env
            progress("train: warming up past learning_starts")
            ours = {
                be: _crestrl_runner(Path(tmp) / be, [*TRAIN_SETTINGS, f"leader_agent.backend={be}"])
                for be in TRAIN_BACKENDS
            }
            theirs = None if missing else _sb3_runner()
            warm = max(1, s.train_steps // 4)
            for run in ours.values():
                run(warm)
            if theirs is not None:
                theirs(warm)
            a: dict[str, list[float]] = {be: [] for be in TRAIN_BACKENDS}
            b: list[float] = []
            for k in range(s.train_repeats):
                progress(f"train: sample {k + 1}/{s.train_repeats}")
                for be, run in ours.items():
                    a[be].append(s.train_steps / run(s.train_steps))
                if theirs is not None:
                    b.append(s.train_steps / theirs(s.train_steps))
    finally:
        torch.set_num_threads(threads)
    rows = [_row(f"crestrl DDPG, backend {be}", "training steps/s", a[be]) for be in TRAIN_BACKENDS]
    ratios = []
    speedups: dict[str, float | None] = {be: None for be in TRAIN_BACKENDS}
    if missing:
        rows.append({"name": "Stable-Baselines3 DDPG", **_skipped(missing)})
    else:
        import stable_baselines3

        rows.append(
            _row(f"Stable-Baselines3 DDPG {stable_baselines3.__version__}", "training steps/s", b)
        )
        for be in TRAIN_BACKENDS:
            ratios.append(
                _ratio(f"crestrl ({be}) / Stable-Baselines3 (training steps/s)", a[be], b)
            )
            speedups[be] = ratios[-1]["median"]
    speedup = speedups[TRAIN_BACKENDS[0]]
    return {
        "status": "ok",
        "unit": "training steps per second: one env step plus one gradient update (critic and "
        "actor) of batch 64 on 64-128-64 networks, one torch thread, single_leader",
        "rows": rows,
        "ratios": ratios,
        "summary": {
            "train_speedup_vs_sb3": speedup,
            **{f"train_speedup_vs_sb3_{be}": v for be, v in speedups.items()},
        },
    }


# ------------------------------------------------------------------------------ scaling


def _fit_exponent(ns: Sequence[float], costs: Sequence[float]) -> float:
    """Least-squares slope of log(cost) against log(n)."""
    slope = np.polyfit(np.log(np.asarray(ns, float)), np.log(np.asarray(costs, float)), 1)[0]
    return float(slope)


def _world_runner(n: int, steps: int, seed: int) -> Callable[[], float]:
    from crestrl.config import load_config
    from crestrl.world import World

    cfg = load_config("single_leader", [f"leaders.count={n}", *SCALING_OVERRIDES])
    world = World(cfg, 1)
    sensing = world.reset([np.random.default_rng(seed)])
    rng = np.random.default_rng(seed + 1)

    def run() -> float:
        nonlocal sensing
        psi = rng.uniform(0.0, 2.0 * np.pi, size=(steps, 1, n))
        dirs = np.stack([np.cos(psi), np.sin(psi)], axis=-1)
        t0 = time.perf_counter()
        for d in dirs:
            world.step(d, sensing)
            sensing = world.sense()
            if world.ended[0]:
                sensing = world.reset([rng])
        return (time.perf_counter() - t0) / steps

    return run


def bench_scaling(s: BenchSettings, progress: Progress) -> dict[str, Any]:
    """World-step cost against the cell count; C3a step cost against the grid size."""
    from crestrl.fields import diffuse

    with _numba_threads(1):
        runners = {n: _world_runner(n, s.scaling_steps, seed=n) for n in s.scaling_cells}
        for run in runners.values():
            run()  # warm-up
        cells: dict[int, list[float]] = {n: [] for n in s.scaling_cells}
        grids = {n: _c3a_case(n) for n in s.grid_sizes}
        fields = {n: g[3].copy() for n, g in grids.items()}

        def c3a(n: int) -> None:
            _, r, held, _, _ = grids[n]
            diffuse(fields[n], held, 1.0, r, 0.0, False, C3A_SUBSTEPS)

        for n in s.grid_sizes:
            c3a(n)
        grid_ms: dict[int, list[float]] = {n: [] for n in s.grid_sizes}
        for k in range(s.repeats):
            progress(f"scaling: round {k + 1}/{s.repeats}")
            for n in s.scaling_cells:  # round robin: drifts hit every cell count
                cells[n].append(1e6 * runners[n]())
            for n in s.grid_sizes:
                grid_ms[n].append(1e3 * _time(partial(c3a, n), max(1, s.diffusion_calls)))
    cell_rows = [
        _row(f"world step, {n} cell{'s' if n > 1 else ''}", "us", cells[n], cells=n)
        for n in s.scaling_cells
    ]
    fit_n = [n for n in s.scaling_cells if n >= s.scaling_fit_from]
    exponent = _fit_exponent(fit_n, [statistics.median(cells[n]) for n in fit_n])
    grid_rows = [
        _row(
            f"C3a step, {n} x {n} nodes",
            "ms",
            grid_ms[n],
            nodes=n * n,
            ns_per_node_substep=statistics.median(grid_ms[n]) * 1e6 / (n * n * C3A_SUBSTEPS),
        )
        for n in s.grid_sizes
    ]
    grid_exp = _fit_exponent(
        [n * n for n in s.grid_sizes], [statistics.median(grid_ms[n]) for n in s.grid_sizes]
    )
    return {
        "status": "ok",
        "cells_case": "World.step + World.sense of one world: contact forces by cell list, "
        "leapfrog, arrival, Sdf1 sensing, no C3a; single_leader with "
        + ", ".join(SCALING_OVERRIDES)
        + "; random unit directions drawn before timing; numba on one thread",
        "fit": f"least squares of log(cost) on log(N) over N >= {s.scaling_fit_from} "
        f"({', '.join(map(str, fit_n))})",
        "rows": cell_rows,
        "grid_case": f"compiled C3a step ({C3A_SUBSTEPS} substeps, float64, one thread, "
        f"{C3A_SOURCES} sources)",
        "grid_rows": grid_rows,
        "summary": {
            "scaling_exponent_cells": exponent,
            "c3a_grid_exponent_nodes": grid_exp,
            "c3a_step_ms_by_grid": {str(n): statistics.median(grid_ms[n]) for n in s.grid_sizes},
        },
    }


# ------------------------------------------------------------------------------ video


def _video_missing() -> str | None:
    """Why the video section cannot run (the ``video`` extra is missing), or None."""
    try:
        import imageio_ffmpeg
        import PIL  # noqa: F401

        imageio_ffmpeg.get_ffmpeg_exe()
    except (ImportError, RuntimeError) as exc:
        return f"the video extra is not installed ({exc}); pip install 'crestrl[video]'"
    return None


def _video_trajectory(n_frames: int) -> Any:
    """A synthetic 3.3-sized episode (20 NC cells drifting up, 20 placodes, C3a every 5th frame
    on 51 x 51 nodes), so that no simulation is timed."""
    from crestrl.config import load_config
    from crestrl.io.trajectory import Trajectory
    from crestrl.kinds import ARRIVED, FOLLOWER, LEADER, MOVING, PLACODE
    from crestrl.world import sdf1_field

    cfg = load_config("leaders_followers")
    rng = np.random.default_rng(0)
    nc, placodes = 20, np.asarray(cfg.placode_positions())
    start = np.column_stack([rng.uniform(2.5, 7.5, nc), rng.uniform(0.5, 3.5, nc)])
    steps = rng.normal(0.0, 0.01, (n_frames, nc, 2))
    steps[..., 1] += 0.004  # a random walk drifting up
    cells = np.clip(start + np.cumsum(steps, axis=0), 0.25, 9.75)
    pos = np.concatenate([cells, np.broadcast_to(placodes, (n_frames, *placodes.shape))], 1)
    states = np.full(pos.shape[:2], MOVING)
    states[:, nc:] = ARRIVED
    states[n_frames // 2 :, :5] = ARRIVED
    kinds = [LEADER] * 5 + [FOLLOWER] * 15 + [PLACODE] * len(placodes)
    c3a_frames = np.arange(0, n_frames, 5)
    # A smooth stand-in for C3a (video encoders compress noise badly): a bump on every cell.
    nodes = np.arange(51) * 0.2
    gx, gy = np.meshgrid(nodes, nodes)
    c3a = np.empty((len(c3a_frames), 51, 51), dtype=np.float32)
    for k, t in enumerate(c3a_frames):
        d2 = (gx[..., None] - cells[t, :, 0]) ** 2 + (gy[..., None] - cells[t, :, 1]) ** 2
        c3a[k] = np.exp(-d2 / 2.0).sum(axis=2)
    return Trajectory(
        positions=pos,
        velocities=np.zeros_like(pos),
        states=states,
        kinds=np.array(kinds),
        diameters=np.full(len(kinds), 0.5),
        steps=np.arange(n_frames),
        dt=0.1,
        box=10.0,
        c3a=c3a,
        c3a_frames=c3a_frames,
        sdf1=sdf1_field(cfg)[::2, ::2].astype(np.float32),
        field_spacing=0.2,
    )


VIDEO_PIXELS = 480
#: GIF and matplotlib rows draw every this many frames of the episode (they are slower).
VIDEO_GIF_STRIDE = 5
VIDEO_MPL_STRIDE = 10


def bench_video(s: BenchSettings, progress: Progress) -> dict[str, Any]:
    """Frames per second of the NumPy renderer (alone, MP4, GIF) and of the matplotlib one."""
    missing = _video_missing()
    if missing:
        return _skipped(missing)
    from crestrl.config import load_config
    from crestrl.drawing.render import Renderer
    from crestrl.drawing.video import FrameRenderer, render_video
    from crestrl.world import World

    traj = _video_trajectory(s.video_frames)
    n = traj.n_frames
    renderers = {f: FrameRenderer(traj, field=f, pixels=VIDEO_PIXELS) for f in ("c3a", "sdf1")}
    world = World(load_config("leaders_followers"))
    world.reset(positions=traj.positions[0, :20])
    mpl = Renderer(pixels=VIDEO_PIXELS)
    mpl_frames = range(0, n, VIDEO_MPL_STRIDE)

    def frames(field: str) -> float:
        t0 = time.perf_counter()
        for t in range(n):
            renderers[field].frame(t)
        return n / (time.perf_counter() - t0)

    def encoded(suffix: str, tmp: Path) -> float:
        stride = VIDEO_GIF_STRIDE if suffix == "gif" else 1
        info = render_video(
            traj, tmp / f"b.{suffix}", pixels=VIDEO_PIXELS, stride=stride, progress=False
        )
        return info.frames / info.seconds

    def matplotlib() -> float:
        t0 = time.perf_counter()
        for t in mpl_frames:
            world.positions[0, :20] = traj.positions[t, :20]
            mpl.draw(world)
        return len(mpl_frames) / (time.perf_counter() - t0)

    names = ("frame c3a", "frame sdf1", "mp4", "gif", "matplotlib")
    fps: dict[str, list[float]] = {k: [] for k in names}
    with tempfile.TemporaryDirectory() as tmp:
        frames("c3a")  # warm-up
        matplotlib()
        for k in range(s.video_repeats):
            progress(f"video: round {k + 1}/{s.video_repeats}")
            # Alternating, within one round: every row once.
            fps["frame c3a"].append(frames("c3a"))
            fps["frame sdf1"].append(frames("sdf1"))
            fps["mp4"].append(encoded("mp4", Path(tmp)))
            fps["gif"].append(encoded("gif", Path(tmp)))
            fps["matplotlib"].append(matplotlib())
    labels = {
        "frame c3a": "NumPy frames, C3a heat map, drawing only",
        "frame sdf1": "NumPy frames, Sdf1 heat map, drawing only",
        "mp4": "MP4 (H.264): drawing and encoding",
        "gif": f"GIF (every {VIDEO_GIF_STRIDE}th frame): drawing and encoding",
        "matplotlib": f"matplotlib env renderer (every {VIDEO_MPL_STRIDE}th frame)",
    }
    rows = [_row(labels[k], "frames/s", fps[k]) for k in names]
    ratios = [_ratio("NumPy frames / matplotlib renderer", fps["frame c3a"], fps["matplotlib"])]
    return _measured(
        f"a synthetic {n}-frame episode of 20 NC cells and 20 placodes at {VIDEO_PIXELS} px, "
        "C3a stored every 5th frame on 51 x 51 nodes",
        rows,
        ratios,
        video_frames_per_second=rows[0]["median"],
        video_mp4_frames_per_second=rows[2]["median"],
        video_speedup_vs_matplotlib=ratios[0]["median"],
    )


# ------------------------------------------------------------------------------ collective

COLLECTIVE_SCENARIOS = ("leaders_coa", "leaders_followers")

#: The C3a set-ups timed side by side: the paper's fields and each cheap scheme
#: (docs/model.md 2.18), as config overrides.
C3A_SETUPS: dict[str, tuple[str, ...]] = {
    "paper fields": (),
    "coarse fields": ("c3a.scheme=coarse",),
    "window fields": ("c3a.scheme=window",),
    # The compiled learners (leader_agent.backend, equal to torch up to float32 rounding).
    "window fields, numba learners": (
        "c3a.scheme=window",
        "leader_agent.backend=numba",
        "follower_agent.backend=numba",
    ),
    # The same on every numba thread (train.sim_threads = 0, the default: both cores here).
    "window fields, numba learners, all cores": (
        "c3a.scheme=window",
        "leader_agent.backend=numba",
        "follower_agent.backend=numba",
        "train.sim_threads=0",
    ),
}
#: The declared training set-up that ``collective_train_speedup`` and
#: ``c3a_direction_error_deg`` report (its c3a keys at their defaults), and the same on one
#: thread (``collective_train_speedup_one_thread``).
TRAINING_SETUP = "window fields, numba learners, all cores"
ONE_THREAD_SETUP = "window fields, numba learners"
#: Training as the scenario declares it, with updates from the first rounds and no budget end,
#: on one numba thread unless a set-up says otherwise.
COLLECTIVE_TRAIN = (
    "train.sim_threads=1",
    "leader_agent.learning_starts=500",
    "follower_agent.learning_starts=500",
    "train.total_env_steps=1000000000",
    "train.log_every=1000000000",
    "train.checkpoint_every=1000000000",
)


def _collective_runner(workdir: Path, scenario: str, settings: Sequence[str]) -> tuple[Runner, int]:
    """A trainer of ``scenario`` past learning_starts and its numba thread count; ``run(n)``
    times n training steps on that many threads and returns the seconds per world step."""
    from crestrl.config import load_config
    from crestrl.training.trainer import Trainer

    cfg = load_config(scenario, list(settings))
    workdir.mkdir(parents=True, exist_ok=True)
    trainer = Trainer(cfg, workdir)  # sets numba's thread count to its own (train.sim_threads)
    threads = trainer.sim_threads
    while not all(a.ready for a in trainer.agents.values()):
        trainer.step()

    def run(n: int) -> float:
        # Trainers built later set other counts: each run restores its own.
        with _numba_threads(threads):
            before = trainer.c.env_steps
            t0 = time.perf_counter()
            for _ in range(n):
                trainer.step()
            return (time.perf_counter() - t0) / (trainer.c.env_steps - before)

    return run, threads


def _collective_training(
    s: BenchSettings, progress: Progress
) -> tuple[list[dict[str, Any]], list[dict[str, Any]], dict[str, Any]]:
    """World steps per second of training, paper fields on one thread against each cheap
    scheme (on one thread, and the declared set-up on every numba thread)."""
    import torch

    rows: list[dict[str, Any]] = []
    ratios: list[dict[str, Any]] = []
    speedups: dict[str, float] = {}
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        with _numba_threads(1), tempfile.TemporaryDirectory(prefix="crestrl-bench-") as tmp:
            for scenario in COLLECTIVE_SCENARIOS:
                worlds = [f"train.n_worlds={s.collective_worlds}"] if s.collective_worlds else []
                runners = {}
                threads_of = {}
                for name, sets in C3A_SETUPS.items():
                    progress(f"collective: {scenario}, {name}, warming up")
                    runners[name], threads_of[name] = _collective_runner(
                        Path(tmp) / f"{scenario}-{name}",
                        scenario,
                        [*COLLECTIVE_TRAIN, *worlds, *sets],
                    )
                    runners[name](max(1, s.collective_steps // 4))
                t: dict[str, list[float]] = {name: [] for name in C3A_SETUPS}
                for k in range(s.collective_repeats):
                    progress(f"collective: {scenario} {k + 1}/{s.collective_repeats}")
                    for name, run in runners.items():
                        t[name].append(1.0 / run(s.collective_steps))
                for name in C3A_SETUPS:
                    n = threads_of[name]
                    rows.append(
                        _row(
                            f"{scenario}, training, {name}, {n} numba thread{'s' * (n > 1)}",
                            "world steps/s",
                            t[name],
                            scenario=scenario,
                            setup=name,
                            threads=n,
                        )
                    )
                for name in C3A_SETUPS:
                    if name == "paper fields":
                        continue
                    ratios.append(
                        _ratio(
                            f"{scenario}: {name} / paper fields (training world steps/s)",
                            t[name],
                            t["paper fields"],
                        )
                    )
                    speedups[f"{scenario}/{name}"] = ratios[-1]["median"]
    finally:
        torch.set_num_threads(threads)
    summary = {
        "collective_train_speedup": speedups[f"leaders_followers/{TRAINING_SETUP}"],
        "collective_train_speedup_one_thread": speedups[f"leaders_followers/{ONE_THREAD_SETUP}"],
        "collective_train_speedups": speedups,
    }
    return rows, ratios, summary


def _c3a_keys(sets: Sequence[str]) -> tuple[str, ...]:
    """The ``c3a.*`` overrides of a set-up: what decides its fields."""
    return tuple(x for x in sets if x.startswith("c3a."))


def _collective_directions(
    s: BenchSettings, progress: Progress
) -> tuple[list[dict[str, Any]], list[dict[str, Any]], dict[str, Any]]:
    """The angle between the C3a directions sensed on each cheap scheme and on the paper's
    fields, along agent-based trajectories recorded on the paper's fields."""
    from crestrl.config import load_config
    from crestrl.experiments.fidelity import compare, record, replay

    rows: list[dict[str, Any]] = []
    errors: dict[str, float] = {}
    episodes, steps = s.collective_record
    # One comparison per distinct set of fields (set-ups that differ only in the learner
    # share their fields).
    fields = {_c3a_keys(sets): name for name, sets in reversed(C3A_SETUPS.items())}
    with _numba_threads(1):
        for scenario in COLLECTIVE_SCENARIOS:
            progress(f"collective: recording {episodes} agent-based {scenario} episodes")
            base = load_config(scenario)
            rec = record(base, episodes, 0, steps)
            for name, sets in C3A_SETUPS.items():
                if not _c3a_keys(sets):
                    continue
                if fields[_c3a_keys(sets)] != name:
                    errors[f"{scenario}/{name}"] = errors[f"{scenario}/{fields[_c3a_keys(sets)]}"]
                    continue
                got = compare(rec, replay(load_config(scenario, list(sets)), rec))
                rows.append(
                    {
                        "name": f"{scenario}, {name}: sensed C3a direction vs paper fields",
                        "scenario": scenario,
                        "setup": name,
                        **got,
                    }
                )
                errors[f"{scenario}/{name}"] = got["mean_deg"]
    summary = {
        "c3a_direction_error_deg": errors[f"leaders_followers/{TRAINING_SETUP}"],
        "c3a_direction_errors_deg": errors,
    }
    return rows, [], summary


# The parts of the collective section, run in this order; each returns (rows, ratios, summary).
# Rows of other set-ups (numba threads, batched evaluation) join as further parts.
COLLECTIVE_PARTS: tuple[
    Callable[
        [BenchSettings, Progress],
        tuple[list[dict[str, Any]], list[dict[str, Any]], dict[str, Any]],
    ],
    ...,
] = (_collective_training, _collective_directions)


def bench_collective(s: BenchSettings, progress: Progress) -> dict[str, Any]:
    """Training world steps/s of 3.2 and 3.3 on the paper's fields and on the cheap schemes,
    and how far the cheap schemes sense from the paper's fields."""
    try:
        import torch  # noqa: F401
    except ImportError:
        reason = "torch is not installed (the 'train' extra)"
        return {**_skipped(reason), "summary": {k: None for k in SUMMARY_KEYS["collective"]}}
    rows: list[dict[str, Any]] = []
    ratios: list[dict[str, Any]] = []
    directions: list[dict[str, Any]] = []
    summary: dict[str, Any] = {}
    for part in COLLECTIVE_PARTS:
        r, q, m = part(s, progress)
        (directions if part is _collective_directions else rows).extend(r)
        ratios.extend(q)
        summary.update(m)
    cores = bench_cores(s, progress)
    summary.update(cores.pop("summary"))
    return {
        "status": "ok",
        "unit": "world steps per second of crestrl training (one env step of one world; a "
        "training step over W worlds counts W), updates and acting included, one torch "
        "thread and the numba threads each row names; set-ups alternate within each round",
        "rows": rows,
        "ratios": ratios,
        "directions": directions,
        "direction_case": f"agent-based episodes of seed 0 recorded on the paper's fields "
        f"({s.collective_record[0]} episodes, up to {s.collective_record[1]} steps), replayed "
        "on each scheme: angle between the sensed C3a gradients over moving cells where both "
        "have a cue (mean, 95th percentile) and the fraction of cell-steps where exactly one "
        "has none",
        "summary": summary,
        # one against two simulator threads, and batched 3.3 evaluation (bench_cores)
        "cores": cores,
    }


# ------------------------------------------------------------------------------ the run


# ------------------------------------------------------------------------------ both cores

#: Per level: (timing rounds, trainer steps per training sample, 3.3 episodes per case of the
#: evaluation rows, their max_steps). Rows of the collective measurements: one against two
#: simulator threads in training, and 3.3 evaluation one episode at a time against batched.
CORES_SETTINGS: dict[str, tuple[int, int, int, int]] = {
    "full": (5, 12, 4, 150),
    "quick": (3, 6, 2, 100),
    "smoke": (1, 1, 1, 3),
}
CORES_SCENARIOS = ("leaders_coa", "leaders_followers")
# Small replay warm-ups, so that a sample times world steps and learner updates together.
CORES_TRAIN_SETS = (
    "leader_agent.learning_starts=256",
    "follower_agent.learning_starts=256",
    "leader_agent.memory_size=20000",
    "follower_agent.memory_size=20000",
    "train.checkpoint_every=100000000",
    "train.log_every=100000000",
    "train.total_env_steps=100000000",
)


def _cpu_seconds() -> float:
    r = os.times()
    return r.user + r.system


def _cores_train_runner(scenario: str, workdir: Path) -> Callable[[int], tuple[float, float]]:
    """``run(n)``: (world steps per second, cores used) over ``n`` trainer steps."""
    from crestrl.config import load_config
    from crestrl.training.trainer import Trainer

    cfg = load_config(scenario, list(CORES_TRAIN_SETS))
    workdir.mkdir(parents=True, exist_ok=True)
    trainer = Trainer(cfg, workdir)
    learners = [trainer.agents[name] for name in sorted(trainer.learning)]
    while not all(a.ready for a in learners):
        trainer.step()

    def run(n: int) -> tuple[float, float]:
        t0, c0 = time.perf_counter(), _cpu_seconds()
        for _ in range(n):
            trainer.step()
        wall = time.perf_counter() - t0
        return n * trainer.env.n_worlds / wall, (_cpu_seconds() - c0) / wall

    return run


def bench_collective_threads(s: BenchSettings, progress: Progress) -> dict[str, Any]:
    """Training world steps per second of the C3a scenarios on one and on two numba threads
    (paper fields, torch on one thread), in alternation within one process."""
    rounds, steps, _, _ = CORES_SETTINGS[s.level]
    two = min(2, _all_threads())
    rows: list[dict[str, Any]] = []
    ratios: list[dict[str, Any]] = []
    speedup: dict[str, float] = {}
    cpu_cost: dict[str, float] = {}
    with tempfile.TemporaryDirectory() as tmp:
        for scenario in CORES_SCENARIOS:
            run = _cores_train_runner(scenario, Path(tmp) / scenario)
            rate: dict[int, list[float]] = {1: [], two: []}
            used: dict[int, list[float]] = {1: [], two: []}
            for k in range(rounds):
                for t in (1, two):
                    progress(f"collective: {scenario} training, {t} thread(s) {k + 1}/{rounds}")
                    with _numba_threads(t):
                        r, c = run(steps)
                    rate[t].append(r)
                    used[t].append(c)
            for t in (1, two):
                rows.append(
                    _row(
                        f"{scenario} training, numba {t} thread(s) (cores used "
                        f"{statistics.median(used[t]):.2f})",
                        "world steps/s",
                        rate[t],
                        scenario=scenario,
                        threads=t,
                        cores_used=statistics.median(used[t]),
                    )
                )
            ratio = _ratio(f"{scenario} training: {two} / 1 thread(s)", rate[two], rate[1])
            ratios.append(ratio)
            speedup[scenario] = ratio["median"]
            # CPU seconds per world step, two threads over one: what sharing the work costs
            # (spinning or idle waiting shows here), whatever the other processes leave.
            cpu = {t: [c / r for c, r in zip(used[t], rate[t], strict=True)] for t in rate}
            ratio = _ratio(f"{scenario} training: CPU per world step, {two} / 1", cpu[two], cpu[1])
            ratios.append(ratio)
            cpu_cost[scenario] = ratio["median"]
    return {
        "rows": rows,
        "ratios": ratios,
        "summary": {
            "collective_threads_speedup": speedup,
            "collective_threads_cpu_cost": cpu_cost,
        },
    }


def _cores_eval_runner(
    batched: bool, episodes: int, max_steps: int
) -> Callable[[], tuple[float, float]]:
    """``run()``: (3.3 episodes per minute, cores used) of the agent-based model on
    ``leaders_followers``, ``episodes`` starts with and ``episodes`` without their leaders:
    one episode at a time, or every episode of both cases as worlds of one batched world."""
    from crestrl.config import load_config
    from crestrl.experiments.simulate import Case, simulate, simulate_cases
    from crestrl.reproduce.cases import remove_leaders, rule_factory

    cfg = load_config("leaders_followers", [f"episode.max_steps={max_steps}"])

    def run() -> tuple[float, float]:
        t0, c0 = time.perf_counter(), _cpu_seconds()
        if batched:
            cases = [
                Case(rule_factory, episodes, 0, batch=episodes, edit_start=edit)
                for edit in (None, remove_leaders)
            ]
            simulate_cases(cfg, cases)
        else:
            for edit in (None, remove_leaders):
                simulate(cfg, rule_factory, episodes, 0, batch=1, edit_start=edit)
        wall = time.perf_counter() - t0
        return 2 * episodes * 60 / wall, (_cpu_seconds() - c0) / wall

    return run


def bench_collective_evaluation(s: BenchSettings, progress: Progress) -> dict[str, Any]:
    """3.3 evaluation episodes per minute: one episode at a time against batched, both on the
    simulator's automatic thread count, in alternation."""
    rounds, _, episodes, max_steps = CORES_SETTINGS[s.level]
    runs = {b: _cores_eval_runner(b, episodes, max_steps) for b in (False, True)}
    rate: dict[bool, list[float]] = {False: [], True: []}
    used: dict[bool, list[float]] = {False: [], True: []}
    for k in range(rounds):
        for b in (False, True):
            progress(f"collective: 3.3 evaluation, {'batched' if b else 'sequential'} {k + 1}")
            r, c = runs[b]()
            rate[b].append(r)
            used[b].append(c)
    names = {False: "one episode at a time", True: "batched (one world per episode)"}
    rows = [
        _row(
            f"3.3 evaluation (leaders_followers, rule, {episodes} starts with and without "
            f"leaders, max_steps {max_steps}), {names[b]} (cores used "
            f"{statistics.median(used[b]):.2f})",
            "episodes/min",
            rate[b],
            batched=b,
            cores_used=statistics.median(used[b]),
        )
        for b in (False, True)
    ]
    ratio = _ratio(
        "3.3 evaluation: batched / one at a time (episodes/min)", rate[True], rate[False]
    )
    return {
        "rows": rows,
        "ratios": [ratio],
        "summary": {"evaluation_batched_speedup": ratio["median"]},
    }


def bench_cores(s: BenchSettings, progress: Progress) -> dict[str, Any]:
    """Both cores: :func:`bench_collective_threads` and :func:`bench_collective_evaluation`."""
    parts = [bench_collective_threads(s, progress), bench_collective_evaluation(s, progress)]
    summary: dict[str, Any] = {}
    for part in parts:
        summary.update(part["summary"])
    return _measured(
        "the simulator on one and on two numba threads (threading layer "
        f"{_layer_name()}), torch on one; 'cores used' is process CPU time over wall time, "
        "which on a shared machine also shows how much of it the others left",
        [r for part in parts for r in part["rows"]],
        [r for part in parts for r in part["ratios"]],
        **summary,
    )


def _layer_name() -> str:
    from crestrl._numba_setup import active_threading_layer

    return active_threading_layer()


SUMMARY_KEYS: dict[str, tuple[str, ...]] = {
    "diffusion": (
        "diffusion_speedup_f64",
        "diffusion_speedup_f32",
        "c3a_step_ms_f64",
        "c3a_step_ms_f32",
        "batched_per_world_ratio",
        "batched_per_world_ratio_f32",
    ),
    "envs": ("env_steps_per_second", "forksafe_layer_cost"),
    "train": ("train_speedup_vs_sb3", "train_speedup_vs_sb3_numba", "train_speedup_vs_sb3_torch"),
    "scaling": ("scaling_exponent_cells", "c3a_grid_exponent_nodes", "c3a_step_ms_by_grid"),
    "collective": (
        "collective_train_speedup",
        "collective_train_speedup_one_thread",
        "c3a_direction_error_deg",
        "collective_train_speedups",
        "c3a_direction_errors_deg",
    ),
    "video": (
        "video_frames_per_second",
        "video_mp4_frames_per_second",
        "video_speedup_vs_matplotlib",
    ),
    "collective_cores": (
        "collective_threads_speedup",
        "collective_threads_cpu_cost",
        "evaluation_batched_speedup",
    ),
}

_RUNNERS: dict[str, Callable[[BenchSettings, Progress], dict[str, Any]]] = {
    "diffusion": bench_diffusion,
    "envs": bench_envs,
    "train": bench_train,
    "scaling": bench_scaling,
    "video": bench_video,
    "collective": bench_collective,
}


def _version(dist: str) -> str | None:
    try:
        return importlib.metadata.version(dist)
    except importlib.metadata.PackageNotFoundError:
        return None


def _load() -> list[float] | None:
    try:
        return [round(x, 2) for x in os.getloadavg()]
    except (AttributeError, OSError):
        return None


def environment() -> dict[str, Any]:
    """Versions, CPU and thread settings of this run."""
    try:
        usable = len(os.sched_getaffinity(0))
    except AttributeError:
        usable = os.cpu_count() or 1
    return {
        "crestrl": __version__,
        "python": platform.python_version(),
        "numpy": np.__version__,
        "numba": numba.__version__,
        "torch": _version("torch"),
        "gymnasium": _version("gymnasium"),
        "pettingzoo": _version("pettingzoo"),
        "stable_baselines3": _version("stable-baselines3"),
        "platform": platform.platform(),
        "cpu": cpu_name(),
        "cpu_count": os.cpu_count(),
        "cpus_usable": usable,
        "numba_threads_max": _all_threads(),
        "numba_threading_layer": str(numba.config.THREADING_LAYER),  # type: ignore[attr-defined]
    }


def _progress_printer(enabled: bool) -> Progress:
    start = time.perf_counter()

    def say(message: str) -> None:
        if enabled:
            elapsed = time.perf_counter() - start
            print(f"[bench {elapsed:6.1f}s] {message}", file=sys.stderr, flush=True)

    return say


def run_bench(
    level: str = "full",
    *,
    only: Sequence[str] | None = None,
    progress: bool = True,
) -> dict[str, Any]:
    """Run the selected sections at ``level`` (a key of :data:`LEVELS`); return bench.json's dict.

    Raises:
        CrestrlError: for an unknown level or section.
    """
    if level not in LEVELS:
        raise CrestrlError(f"unknown bench level {level!r}; expected one of {', '.join(LEVELS)}")
    chosen = list(SECTIONS) if not only else list(dict.fromkeys(only))
    unknown = [x for x in chosen if x not in SECTIONS]
    if unknown:
        raise CrestrlError(
            f"unknown bench section {unknown[0]!r}; expected some of {', '.join(SECTIONS)}"
        )
    settings = LEVELS[level]
    say = _progress_printer(progress)
    load_start = _load()
    started = time.perf_counter()
    sections: dict[str, Any] = {}
    summary: dict[str, Any] = {k: None for keys in SUMMARY_KEYS.values() for k in keys}
    for name in SECTIONS:
        if name not in chosen:
            sections[name] = _skipped("not selected (--only)")
            continue
        say(f"{name}: start")
        t0 = time.perf_counter()
        result = _RUNNERS[name](settings, say)
        result["seconds"] = time.perf_counter() - t0
        summary.update(result.pop("summary", {}))
        sections[name] = result
        say(f"{name}: done in {result['seconds']:.1f} s")
    return {
        "format": "crestrl-bench-1",
        "level": level,
        "created": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
        "seconds": time.perf_counter() - started,
        **summary,
        "environment": {
            **environment(),
            "load_average_start": load_start,
            "load_average_end": _load(),
        },
        "settings": {
            **asdict(settings),
            "sections": chosen,
            "c3a": {"substeps": C3A_SUBSTEPS, "sources": C3A_SOURCES, "radius": C3A_RADIUS},
            "train_settings": list(TRAIN_SETTINGS),
            "sb3_settings": SB3_SETTINGS,
            "scaling_overrides": list(SCALING_OVERRIDES),
            "collective": {
                "setups": {k: list(v) for k, v in C3A_SETUPS.items()},
                "training_setup": TRAINING_SETUP,
                "train_overrides": list(COLLECTIVE_TRAIN),
            },
            "video": {
                "pixels": VIDEO_PIXELS,
                "gif_stride": VIDEO_GIF_STRIDE,
                "matplotlib_stride": VIDEO_MPL_STRIDE,
            },
        },
        "sections": sections,
    }


# ------------------------------------------------------------------------------ markdown


def _num(x: float) -> str:
    """A number with three significant digits (thousands separated)."""
    if x is None or not math.isfinite(x):
        return "n/a"
    if abs(x) >= 1000:
        return f"{x:,.0f}"
    return f"{x:.3g}" if abs(x) >= 1 else f"{x:.3f}"


def _table(rows: Sequence[dict[str, Any]]) -> list[str]:
    out = ["| row | median | min | max | unit | samples |", "|---|---|---|---|---|---|"]
    for r in rows:
        if r.get("status") == "skipped":
            out.append(f"| {r['name']} | skipped: {r['reason']} | | | | |")
            continue
        out.append(
            f"| {r['name']} | {_num(r['median'])} | {_num(r['min'])} | {_num(r['max'])} | "
            f"{r['unit']} | {r['samples']} |"
        )
    return out


def _ratio_table(ratios: Sequence[dict[str, Any]]) -> list[str]:
    if not ratios:
        return []
    out = ["", "| ratio (pair by pair) | median | min | max |", "|---|---|---|---|"]
    for r in ratios:
        out.append(f"| {r['name']} | **{r['median']:.3g}** | {r['min']:.3g} | {r['max']:.3g} |")
    return out


TITLES = {
    "diffusion": "C3a diffusion step",
    "envs": "Environment steps per second",
    "train": "Training steps per second against Stable-Baselines3",
    "scaling": "Scaling",
    "video": "Video rendering",
    "collective": "Collective stages: the C3a fields of 3.2 and 3.3 training",
}


def _loads(values: Sequence[float] | None) -> str:
    return "n/a" if values is None else " / ".join(f"{v:.2f}" for v in values)


def render_markdown(result: dict[str, Any]) -> str:
    """``bench.md``: the environment, then one table (and its ratios) per section."""
    env = result["environment"]
    lines = [
        f"# crestrl bench ({result['level']})",
        "",
        f"crestrl {env['crestrl']}, Python {env['python']}, NumPy {env['numpy']}, "
        f"numba {env['numba']}, torch {env['torch'] or 'not installed'}, "
        f"Stable-Baselines3 {env['stable_baselines3'] or 'not installed'}; {env['cpu']}, "
        f"{env['cpu_count']} CPUs ({env['cpus_usable']} usable, {env['numba_threads_max']} "
        f"numba threads); load average (1, 5, 15 min) {_loads(env['load_average_start'])} at "
        f"the start, {_loads(env['load_average_end'])} at the end; {result['created']}, "
        f"{result['seconds']:.0f} s.",
        "",
        "Each row: median, min and max over its samples. Ratios are taken pair by pair from "
        "samples measured in alternation (A B A B), so drifts of the machine hit both sides.",
    ]
    for name in SECTIONS:
        sec = result["sections"][name]
        lines += ["", f"## {TITLES[name]}", ""]
        if sec.get("status") == "skipped":
            lines.append(f"Skipped: {sec['reason']}.")
            continue
        for key in ("case", "unit", "cells_case"):
            if key in sec:
                lines += [sec[key][0].upper() + sec[key][1:] + ".", ""]
        lines += _table(sec["rows"])
        lines += _ratio_table(sec.get("ratios", []))
        layer = sec.get("threading_layer")
        if name == "envs" and layer is not None:
            lines += ["", "### numba threading layer: default against fork-safe", ""]
            if layer.get("status") == "skipped":
                lines.append(f"Skipped: {layer['reason']}.")
            else:
                forks = ", ".join(f"{k}: {v}" for k, v in layer["fork_after_step_ok"].items())
                lines += [layer["unit"][0].upper() + layer["unit"][1:] + ".", ""]
                lines += _table(layer["rows"])
                lines += _ratio_table(layer["ratios"])
                lines += ["", f"A child forked after the kernels ran exits cleanly: {forks}."]
        if name == "collective" and sec.get("cores"):
            cores = sec["cores"]
            lines += ["", "### Both cores: simulator threads and batched evaluation", ""]
            lines += [cores["case"][0].upper() + cores["case"][1:] + ".", ""]
            lines += _table(cores["rows"])
            lines += _ratio_table(cores["ratios"])
        if name == "collective" and sec.get("directions"):
            lines += ["", sec["direction_case"][0].upper() + sec["direction_case"][1:] + ".", ""]
            lines += [
                "| scheme | mean (deg) | 95th percentile (deg) | no-cue disagreement | "
                "cell-steps |",
                "|---|---|---|---|---|",
            ]
            for d in sec["directions"]:
                lines.append(
                    f"| {d['name']} | {d['mean_deg']:.3g} | {d['p95_deg']:.3g} | "
                    f"{d['no_cue_disagreement']:.4f} | {d['cell_steps']} |"
                )
        if name == "scaling":
            lines += [
                "",
                f"Fit: {sec['fit']}: `scaling_exponent_cells` = "
                f"**{result['scaling_exponent_cells']:.3f}**.",
                "",
                sec["grid_case"][0].upper() + sec["grid_case"][1:] + ":",
                "",
            ]
            lines += _table(sec["grid_rows"])
            lines += [
                "",
                f"Fit of log(cost) on log(nodes): exponent "
                f"{result['c3a_grid_exponent_nodes']:.3f}.",
            ]
    keys = [k for keys in SUMMARY_KEYS.values() for k in keys if k != "env_steps_per_second"]
    lines += ["", "## Summary", "", "| key | value |", "|---|---|"]
    for k in keys:
        v = result.get(k)
        if isinstance(v, dict):
            text = ", ".join(f"{a}: {_num(b)}" for a, b in v.items())
        else:
            text = "null" if v is None else _num(v)
        lines.append(f"| `{k}` | {text} |")
    return "\n".join(lines) + "\n"


def write_bench(
    out: Path,
    level: str = "full",
    *,
    only: Sequence[str] | None = None,
    force: bool = False,
    progress: bool = True,
    command: list[str] | None = None,
) -> dict[str, Any]:
    """Run :func:`run_bench` and write ``out/bench.json`` and ``out/bench.md``.

    The files are written into a staging directory that replaces ``out`` only at the end (see
    :func:`crestrl.io.rundir.staged_run_dir`), each file atomically.
    """
    from crestrl.io import atomic
    from crestrl.io.rundir import check_can_write, staged_run_dir

    check_can_write(out, force)  # before minutes of measuring
    result = run_bench(level, only=only, progress=progress)
    result["command"] = command
    with staged_run_dir(out, force=force) as stage:
        atomic.write_json(stage / "bench.json", result)
        atomic.write_text(stage / "bench.md", render_markdown(result))
    return result
