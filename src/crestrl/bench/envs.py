"""``crestrl bench`` section ``envs``: env steps per second of ``single_leader``,
``leaders_coa`` and ``leaders_followers`` through the single env (Gymnasium for the one-cell
task, PettingZoo otherwise) and through :class:`~crestrl.envs.BatchEnv`; numba on one thread.
Its ``threading_layer`` part is :mod:`crestrl.bench.layers`."""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from crestrl.bench import layers, timing
from crestrl.bench.settings import BenchSettings, Progress, Section
from crestrl.bench.tables import capitalised, ratio_table, table

__all__ = ["ENV_SCENARIOS", "SECTION", "SUMMARY_KEYS", "run"]

#: The scenarios timed, each through its single env and through BatchEnv.
ENV_SCENARIOS = ("single_leader", "leaders_coa", "leaders_followers")

#: The summary keys of bench.json this section fills (the threading layer's included).
SUMMARY_KEYS = ("env_steps_per_second", *layers.SUMMARY_KEYS)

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


def run(s: BenchSettings, progress: Progress) -> dict[str, Any]:
    """Env steps per second, single env against BatchEnv, in alternation per scenario."""
    import crestrl.envs  # noqa: F401  (registers the Gymnasium id)

    rows: list[dict[str, Any]] = []
    ratios: list[dict[str, Any]] = []
    summary: dict[str, dict[str, float]] = {}
    rng = np.random.default_rng(0)
    with timing.numba_threads(1):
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
                timing.row(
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
                timing.row(
                    f"{scenario}, BatchEnv, {worlds} worlds",
                    "env steps/s",
                    b,
                    scenario=scenario,
                    interface="BatchEnv",
                    worlds=worlds,
                    calls_per_sample=nb,
                )
            )
            ratios.append(timing.ratio(f"{scenario}: BatchEnv / {single_name} (env steps/s)", b, a))
            summary[scenario] = {
                single_name: statistics.median(a),
                "BatchEnv": statistics.median(b),
            }
    layer = layers.run(s, progress)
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


def markdown(sec: dict[str, Any], result: dict[str, Any]) -> list[str]:
    """The threading-layer table of ``bench.md``, after the env rows."""
    del result
    layer = sec.get("threading_layer")
    if layer is None:
        return []
    lines = ["", "### numba threading layer: default against fork-safe", ""]
    if layer.get("status") == "skipped":
        lines.append(f"Skipped: {layer['reason']}.")
        return lines
    forks = ", ".join(f"{k}: {v}" for k, v in layer["fork_after_step_ok"].items())
    lines += [capitalised(layer["unit"]) + ".", ""]
    lines += table(layer["rows"])
    lines += ratio_table(layer["ratios"])
    lines += ["", f"A child forked after the kernels ran exits cleanly: {forks}."]
    return lines


#: The section as ``crestrl bench`` runs it.
SECTION = Section("envs", "Environment steps per second", SUMMARY_KEYS, run, markdown)
