"""``crestrl bench`` section ``scaling``: the cost of a world step (contact forces, no C3a) for
1 to 500 cells with a least-squares fit of log(cost) against log(N) over N >= 10, and the C3a
step for grids of 51, 101 and 201 nodes a side."""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable, Sequence
from functools import partial
from typing import Any

import numpy as np

from crestrl.bench import timing
from crestrl.bench.diffusion import C3A_SOURCES, C3A_SUBSTEPS, c3a_case
from crestrl.bench.settings import BenchSettings, Progress, Section
from crestrl.bench.tables import capitalised, table

__all__ = ["SCALING_OVERRIDES", "SECTION", "SUMMARY_KEYS", "run"]

# single_leader in a 25 x 25 box (500 cells of diameter 0.5 fill 16 % of it), the placode in a
# corner, arrived cells frozen in place so the cell count stays fixed, random directions drawn
# before timing.
#: The config overrides of the scaling section's world.
SCALING_OVERRIDES = [
    "box.size=25",
    "placodes.positions=[[1.0, 1.0]]",
    "arrival.rule=stay",
    "episode.max_steps=10000000",  # the maximum (MAX_EPISODE_STEPS)
]

#: The summary keys of bench.json this section fills.
SUMMARY_KEYS = ("scaling_exponent_cells", "c3a_grid_exponent_nodes", "c3a_step_ms_by_grid")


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


def run(s: BenchSettings, progress: Progress) -> dict[str, Any]:
    """World-step cost against the cell count; C3a step cost against the grid size."""
    from crestrl.fields import diffuse

    with timing.numba_threads(1):
        runners = {n: _world_runner(n, s.scaling_steps, seed=n) for n in s.scaling_cells}
        for runner in runners.values():
            runner()  # warm-up
        cells: dict[int, list[float]] = {n: [] for n in s.scaling_cells}
        grids = {n: c3a_case(n) for n in s.grid_sizes}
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
                grid_ms[n].append(
                    1e3 * timing.time_call(partial(c3a, n), max(1, s.diffusion_calls))
                )
    cell_rows = [
        timing.row(f"world step, {n} cell{'s' if n > 1 else ''}", "us", cells[n], cells=n)
        for n in s.scaling_cells
    ]
    fit_n = [n for n in s.scaling_cells if n >= s.scaling_fit_from]
    exponent = _fit_exponent(fit_n, [statistics.median(cells[n]) for n in fit_n])
    grid_rows = [
        timing.row(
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


def markdown(sec: dict[str, Any], result: dict[str, Any]) -> list[str]:
    """The exponent fits and the grid-size table of ``bench.md``."""
    lines = [
        "",
        f"Fit: {sec['fit']}: `scaling_exponent_cells` = "
        f"**{result['scaling_exponent_cells']:.3f}**.",
        "",
        capitalised(sec["grid_case"]) + ":",
        "",
    ]
    lines += table(sec["grid_rows"])
    lines += [
        "",
        f"Fit of log(cost) on log(nodes): exponent {result['c3a_grid_exponent_nodes']:.3f}.",
    ]
    return lines


#: The section as ``crestrl bench`` runs it.
SECTION = Section("scaling", "Scaling", SUMMARY_KEYS, run, markdown)
