"""The ``cores`` part of the ``collective`` section: training on one against two simulator
threads, 3.3 evaluation one episode at a time against batched, and 3.3 episodes to the cap with
settled C3a fields skipped against every substep run."""

from __future__ import annotations

import statistics
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from crestrl.bench import timing
from crestrl.bench.settings import BenchSettings, Progress

__all__ = ["CORES_SETTINGS", "SETTLE_SETTINGS", "SUMMARY_KEYS", "run"]

#: Per level: (timing rounds, trainer steps per training sample, 3.3 episodes per case of the
#: evaluation rows, their max_steps). Rows of the collective measurements: one against two
#: simulator threads in training, and 3.3 evaluation one episode at a time against batched.
CORES_SETTINGS: dict[str, tuple[int, int, int, int]] = {
    "full": (5, 12, 4, 150),
    "quick": (3, 6, 2, 100),
    "smoke": (1, 1, 1, 3),
}
#: Per level: (timing rounds, episodes per case, max_steps) of the settled-fields rows: 3.3
#: episodes under the paper's follower rule run to the cap, where the followers never arrive
#: and their C3a fields settle after some 3,500 steps.
SETTLE_SETTINGS: dict[str, tuple[int, int, int]] = {
    "full": (2, 2, 6000),
    "quick": (1, 1, 6000),
    "smoke": (1, 1, 3),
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

#: The summary keys of bench.json this part fills (through the collective section).
SUMMARY_KEYS = (
    "collective_threads_speedup",
    "collective_threads_cpu_cost",
    "evaluation_batched_speedup",
    "evaluation_settled_speedup",
)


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
        t0, c0 = time.perf_counter(), timing.cpu_seconds()
        for _ in range(n):
            trainer.step()
        wall = time.perf_counter() - t0
        return n * trainer.env.n_worlds / wall, (timing.cpu_seconds() - c0) / wall

    return run


def threads(s: BenchSettings, progress: Progress) -> dict[str, Any]:
    """Training world steps per second of the C3a scenarios on one and on two numba threads
    (paper fields, torch on one thread), in alternation within one process."""
    rounds, steps, _, _ = CORES_SETTINGS[s.level]
    two = min(2, timing.all_threads())
    rows: list[dict[str, Any]] = []
    ratios: list[dict[str, Any]] = []
    speedup: dict[str, float] = {}
    cpu_cost: dict[str, float] = {}
    with tempfile.TemporaryDirectory() as tmp:
        for scenario in CORES_SCENARIOS:
            runner = _cores_train_runner(scenario, Path(tmp) / scenario)
            rate: dict[int, list[float]] = {1: [], two: []}
            used: dict[int, list[float]] = {1: [], two: []}
            for k in range(rounds):
                for t in (1, two):
                    progress(f"collective: {scenario} training, {t} thread(s) {k + 1}/{rounds}")
                    with timing.numba_threads(t):
                        r, c = runner(steps)
                    rate[t].append(r)
                    used[t].append(c)
            for t in (1, two):
                rows.append(
                    timing.row(
                        f"{scenario} training, numba {t} thread(s) (cores used "
                        f"{statistics.median(used[t]):.2f})",
                        "world steps/s",
                        rate[t],
                        scenario=scenario,
                        threads=t,
                        cores_used=statistics.median(used[t]),
                    )
                )
            ratio = timing.ratio(f"{scenario} training: {two} / 1 thread(s)", rate[two], rate[1])
            ratios.append(ratio)
            speedup[scenario] = ratio["median"]
            # CPU seconds per world step, two threads over one: what sharing the work costs
            # (spinning or idle waiting shows here), whatever the other processes leave.
            cpu = {t: [c / r for c, r in zip(used[t], rate[t], strict=True)] for t in rate}
            ratio = timing.ratio(
                f"{scenario} training: CPU per world step, {two} / 1", cpu[two], cpu[1]
            )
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


def _starts(episodes: int) -> str:
    return f"{episodes} start" if episodes == 1 else f"{episodes} starts"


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
        t0, c0 = time.perf_counter(), timing.cpu_seconds()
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
        return 2 * episodes * 60 / wall, (timing.cpu_seconds() - c0) / wall

    return run


def evaluation(s: BenchSettings, progress: Progress) -> dict[str, Any]:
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
        timing.row(
            f"3.3 evaluation (leaders_followers, rule, {_starts(episodes)} with and without "
            f"leaders, max_steps {max_steps}), {names[b]} (cores used "
            f"{statistics.median(used[b]):.2f})",
            "episodes/min",
            rate[b],
            batched=b,
            cores_used=statistics.median(used[b]),
        )
        for b in (False, True)
    ]
    ratio = timing.ratio(
        "3.3 evaluation: batched / one at a time (episodes/min)", rate[True], rate[False]
    )
    return {
        "rows": rows,
        "ratios": [ratio],
        "summary": {"evaluation_batched_speedup": ratio["median"]},
    }


def _settle_runner(settle: bool, episodes: int, max_steps: int) -> Callable[[], Any]:
    """``run()``: (seconds, settled fraction of the C3a jobs, episodes) of the agent-based
    model on ``leaders_followers``, ``episodes`` starts with and ``episodes`` without their
    leaders as worlds of one batched world, settled fields skipped or not
    (``World.settle_c3a``)."""
    from crestrl.config import load_config
    from crestrl.experiments.simulate import Case, simulate_cases
    from crestrl.reproduce.cases import remove_leaders, rule_factory

    cfg = load_config("leaders_followers", [f"episode.max_steps={max_steps}"])

    def run() -> tuple[float, float, Any]:
        worlds = []

        def factory(world: Any) -> Any:
            world.settle_c3a = settle
            worlds.append(world)
            return rule_factory(world)

        cases = [
            Case(factory, episodes, 0, batch=episodes, edit_start=edit, save_trajectories=episodes)
            for edit in (None, remove_leaders)
        ]
        t0 = time.perf_counter()
        res = simulate_cases(cfg, cases)
        wall = time.perf_counter() - t0
        world = worlds[0]
        return wall, world.c3a_jobs_settled / max(1, world.c3a_jobs), res

    return run


def settling(s: BenchSettings, progress: Progress) -> dict[str, Any]:
    """3.3 episodes to the cap with settled C3a fields skipped against every substep run, in
    alternation; the episodes of both are checked to be the same, bit for bit."""
    rounds, episodes, max_steps = SETTLE_SETTINGS[s.level]
    runs = {b: _settle_runner(b, episodes, max_steps) for b in (False, True)}
    wall: dict[bool, list[float]] = {False: [], True: []}
    frac: list[float] = []
    for k in range(rounds):
        got = {}
        for b in (False, True):
            progress(
                f"collective: 3.3 to the cap, settled fields {'skipped' if b else 'run'} {k + 1}"
            )
            w, f, got[b] = runs[b]()
            wall[b].append(w)
            if b:
                frac.append(f)
        for full, settled in zip(got[False], got[True], strict=True):
            for x, y in zip(full.episodes, settled.episodes, strict=True):
                same = x.arrival_steps == y.arrival_steps and x.steps == y.steps
                assert x.trajectory is not None and y.trajectory is not None
                if not (same and np.array_equal(x.trajectory.positions, y.trajectory.positions)):
                    raise RuntimeError("bench: skipping settled C3a fields changed an episode")
    what = (
        f"3.3 to the cap (leaders_followers, rule, {_starts(episodes)} with and without leaders, "
        f"max_steps {max_steps}, batched; {statistics.median(frac):.0%} of the C3a jobs settled)"
    )
    rows = [
        timing.row(f"{what}, {'settled fields skipped' if b else 'every substep'}", "s", wall[b])
        for b in (False, True)
    ]
    ratio = timing.ratio(
        "3.3 to the cap: every substep / settled fields skipped (seconds; the same episodes)",
        wall[False],
        wall[True],
    )
    return {
        "rows": rows,
        "ratios": [ratio],
        "summary": {"evaluation_settled_speedup": ratio["median"]},
    }


def run(s: BenchSettings, progress: Progress) -> dict[str, Any]:
    """Both cores: ``threads``, ``evaluation`` and ``settling`` of this module."""
    parts = [threads(s, progress), evaluation(s, progress), settling(s, progress)]
    summary: dict[str, Any] = {}
    for part in parts:
        summary.update(part["summary"])
    return timing.measured(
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
