"""Time one C3a particle step: 100 substeps of eq. 9 on 101 x 101 nodes with 10 held sources.

Rows, measured side by side in one run with :mod:`timeit`:

* the NumPy reference (``diffuse_reference``), float64 and float32;
* the numba kernel ``diffuse`` on one thread, float64 and float32;
* ``diffuse_batch`` over 64 independent worlds (all numba threads unless ``--threads``).

Each row prints median / min / max milliseconds per call; compiled rows also print the speedup
``reference / compiled`` (medians, same dtype). Usage::

    python benchmarks/bench_diffusion.py --repeats 50 --json bench.json
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import timeit
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numba
import numpy as np

from crestrl.fields import (
    Grid,
    check_stability,
    diffuse,
    diffuse_batch,
    diffuse_reference,
)

SUBSTEPS = 100  # one particle step of dt = 0.1 in substeps of 0.001
N_SOURCES = 10
RADIUS = 0.25
WORLDS = 64


def _time(fn: Callable[[], object], repeats: int, number: int) -> list[float]:
    """Per-call times in ms: ``repeats`` samples, each the mean over ``number`` calls."""
    fn()  # compile / warm caches outside the timed region
    samples = timeit.repeat(fn, repeat=repeats, number=number)
    return [1e3 * s / number for s in samples]


def _row(name: str, times: list[float], baseline: float | None, per: int = 1) -> dict[str, Any]:
    med = statistics.median(times)
    row: dict[str, Any] = {
        "name": name,
        "median_ms": med,
        "min_ms": min(times),
        "max_ms": max(times),
        "per_world_ms": med / per,
        "speedup": None if baseline is None else baseline / (med / per),
    }
    ratio = "" if baseline is None else f"  {row['speedup']:7.1f}x"
    extra = "" if per == 1 else f"  ({med / per:.4f} ms/world)"
    print(
        f"{name:<34} {med:9.4f} {row['min_ms']:9.4f} {row['max_ms']:9.4f}{ratio}{extra}",
        flush=True,
    )
    return row


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    parser.add_argument("--repeats", type=int, default=30, help="timing samples per row")
    parser.add_argument("--json", type=Path, default=None, help="also write the rows here")
    parser.add_argument(
        "--threads", type=int, default=numba.config.NUMBA_NUM_THREADS, help="threads for batch"
    )
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)

    grid = Grid()
    r = check_stability(1.0, 0.001, grid.spacing, name="c3a")
    rng = np.random.default_rng(args.seed)
    centres = rng.uniform(1.0, 9.0, size=(N_SOURCES, 2))
    held = grid.source_table(centres, RADIUS).ravel()
    start = rng.random(grid.shape)

    print(
        f"numpy {np.__version__}, numba {numba.__version__}, {platform.processor() or 'cpu'}, "
        f"{os.cpu_count()} cpus; {SUBSTEPS} substeps on {grid.shape}, {N_SOURCES} sources"
    )
    print(f"{'row':<34} {'median':>9} {'min':>9} {'max':>9}  (ms per call)")
    rows: list[dict[str, Any]] = []
    numba.set_num_threads(1)  # single-world rows: one core, as in the per-world target
    for dtype in (np.float64, np.float32):
        tag = np.dtype(dtype).name
        C0 = start.astype(dtype)
        ref = _time(
            lambda C0=C0: diffuse_reference(C0, held, 1.0, r, 0.0, "zero_flux", SUBSTEPS),
            args.repeats,
            1,
        )
        rows.append(_row(f"numpy reference {tag}", ref, None))
        C = C0.copy()
        work = np.empty_like(C)
        fast = _time(
            lambda C=C, work=work: diffuse(C, held, 1.0, r, 0.0, False, SUBSTEPS, work),
            args.repeats,
            10,
        )
        rows.append(_row(f"numba diffuse {tag} (1 thread)", fast, statistics.median(ref)))

    numba.set_num_threads(max(1, min(args.threads, numba.config.NUMBA_NUM_THREADS)))
    worlds = np.repeat(start[None], WORLDS, axis=0)
    batch_work = np.empty_like(worlds)
    per_world = [
        grid.source_table(rng.uniform(1.0, 9.0, (N_SOURCES, 2)), RADIUS).ravel()
        for _ in range(WORLDS)
    ]
    table = np.full((WORLDS, max(len(h) for h in per_world)), -1, dtype=np.int64)
    for w, h in enumerate(per_world):
        table[w, : len(h)] = h
    batch = _time(
        lambda: diffuse_batch(worlds, table, 1.0, r, 0.0, False, SUBSTEPS, batch_work),
        max(3, args.repeats // 4),
        1,
    )
    ref64 = rows[0]["median_ms"]  # the float64 reference, per world
    name = f"numba diffuse_batch x{WORLDS} ({numba.get_num_threads()} thr)"
    rows.append(_row(name, batch, ref64, per=WORLDS))

    if args.json is not None:
        args.json.write_text(json.dumps({"substeps": SUBSTEPS, "rows": rows}, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
