"""The ``cores`` part of the ``collective`` section: training on one against two simulator
threads, and 3.3 evaluation one episode at a time against batched."""

from __future__ import annotations

import statistics
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from crestrl.bench import timing
from crestrl.bench.settings import BenchSettings, Progress

__all__ = ["CORES_SETTINGS", "SUMMARY_KEYS", "run"]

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

#: The summary keys of bench.json this part fills (through the collective section).
SUMMARY_KEYS = (
    "collective_threads_speedup",
    "collective_threads_cpu_cost",
    "evaluation_batched_speedup",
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
    ratio = timing.ratio(
        "3.3 evaluation: batched / one at a time (episodes/min)", rate[True], rate[False]
    )
    return {
        "rows": rows,
        "ratios": [ratio],
        "summary": {"evaluation_batched_speedup": ratio["median"]},
    }


def run(s: BenchSettings, progress: Progress) -> dict[str, Any]:
    """Both cores: ``threads`` and ``evaluation`` of this module."""
    parts = [threads(s, progress), evaluation(s, progress)]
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
