"""``crestrl bench`` section ``diffusion``: one C3a particle step, 100 FTCS substeps of eq. 9 on
101 x 101 nodes with 10 held sources: the NumPy reference against the compiled kernel, float64
and float32, on one thread; and ``diffuse_batch`` over 64 worlds on all numba threads, per world
and as a ratio to the single-world cost."""

from __future__ import annotations

from functools import partial
from typing import Any

import numpy as np

from crestrl.bench import timing
from crestrl.bench.settings import BenchSettings, Progress, Section

__all__ = [
    "C3A_RADIUS",
    "C3A_SOURCES",
    "C3A_SUBSTEPS",
    "SECTION",
    "SUMMARY_KEYS",
    "c3a_case",
    "run",
]

#: Substeps of one C3a step: one particle step of dt = 0.1 in substeps of 0.001.
C3A_SUBSTEPS = 100
#: Held sources of the timed C3a field.
C3A_SOURCES = 10
#: Radius of each held source.
C3A_RADIUS = 0.25

#: The summary keys of bench.json this section fills.
SUMMARY_KEYS = (
    "diffusion_speedup_f64",
    "diffusion_speedup_f32",
    "c3a_step_ms_f64",
    "c3a_step_ms_f32",
    "batched_per_world_ratio",
    "batched_per_world_ratio_f32",
)


def c3a_case(n: int, seed: int = 0, worlds: int = 0) -> tuple[Any, float, Any, Any, Any]:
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


def run(s: BenchSettings, progress: Progress) -> dict[str, Any]:
    """The C3a step: reference vs compiled, float64 and float32, single and batched."""
    from crestrl.fields import diffuse, diffuse_batch, diffuse_reference

    _, r, held, start, table = c3a_case(101, worlds=s.batch_worlds)
    threads = timing.all_threads()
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
        with timing.numba_threads(1):
            one(dt)
        with timing.numba_threads(threads):
            batch(dt)
    t: dict[str, list[float]] = {f"{k}{b}": [] for k in ("ref", "one", "batch") for b in (64, 32)}
    for k in range(s.repeats):
        progress(f"diffusion: round {k + 1}/{s.repeats}")
        for dt in dtypes:
            bits = np.dtype(dt).itemsize * 8
            # Alternating, within one round: reference, compiled, batched.
            t[f"ref{bits}"].append(1e3 * timing.time_call(partial(ref, dt)))
            with timing.numba_threads(1):
                t[f"one{bits}"].append(1e3 * timing.time_call(partial(one, dt), s.diffusion_calls))
            with timing.numba_threads(threads):
                t[f"batch{bits}"].append(
                    1e3 * timing.time_call(partial(batch, dt)) / s.batch_worlds
                )
    rows = []
    ratios = []
    for dt in dtypes:
        name = np.dtype(dt).name
        bits = np.dtype(dt).itemsize * 8
        rows.append(timing.row(f"NumPy reference, {name}", "ms", t[f"ref{bits}"], threads=1))
        rows.append(timing.row(f"compiled, {name}, one thread", "ms", t[f"one{bits}"], threads=1))
        rows.append(
            timing.row(
                f"compiled, {name}, {s.batch_worlds} worlds batched, per world",
                "ms",
                t[f"batch{bits}"],
                threads=threads,
            )
        )
        ratios.append(
            timing.ratio(f"speedup {name} (reference / compiled)", t[f"ref{bits}"], t[f"one{bits}"])
        )
        ratios.append(
            timing.ratio(
                f"batched per-world cost / single-world cost, {name} ({threads} threads)",
                t[f"batch{bits}"],
                t[f"one{bits}"],
            )
        )
    return timing.measured(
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


#: The section as ``crestrl bench`` runs it.
SECTION = Section("diffusion", "C3a diffusion step", SUMMARY_KEYS, run)
