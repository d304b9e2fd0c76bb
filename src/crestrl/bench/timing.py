"""The timing helpers of every ``crestrl bench`` section: rows, pairwise ratios, section
results, and numba thread counts held for the length of a measurement."""

from __future__ import annotations

import contextlib
import os
import statistics
import time
from collections.abc import Callable, Iterator, Sequence
from typing import Any

import numba

__all__ = [
    "all_threads",
    "cpu_seconds",
    "measured",
    "numba_threads",
    "ratio",
    "row",
    "skipped",
    "stats",
    "time_call",
]


def stats(samples: Sequence[float]) -> dict[str, Any]:
    """Median, minimum, maximum and count of ``samples``."""
    return {
        "median": statistics.median(samples),
        "min": min(samples),
        "max": max(samples),
        "samples": len(samples),
    }


def row(name: str, unit: str, samples: Sequence[float], **extra: Any) -> dict[str, Any]:
    """One table row: its name, unit, :func:`stats` of ``samples`` and ``extra`` fields."""
    return {"name": name, "unit": unit, **stats(samples), **extra}


def ratio(name: str, numer: Sequence[float], denom: Sequence[float]) -> dict[str, Any]:
    """Pairwise ratios ``numer[k] / denom[k]`` of samples taken in alternation."""
    return {"name": name, **stats([a / b for a, b in zip(numer, denom, strict=True)])}


def skipped(reason: str) -> dict[str, Any]:
    """A section (or row) that did not run, and why."""
    return {"status": "skipped", "reason": reason}


def measured(
    case: str, rows: list[dict[str, Any]], ratios: list[dict[str, Any]], **summary: Any
) -> dict[str, Any]:
    """A section's result: what was timed, its rows and ratios, and its summary keys."""
    return {"status": "ok", "case": case, "rows": rows, "ratios": ratios, "summary": summary}


def time_call(fn: Callable[[], object], number: int = 1) -> float:
    """Seconds per call of ``fn``, averaged over ``number`` consecutive calls."""
    t0 = time.perf_counter()
    for _ in range(number):
        fn()
    return (time.perf_counter() - t0) / number


@contextlib.contextmanager
def numba_threads(n: int) -> Iterator[None]:
    """numba on ``n`` threads (at most its maximum) inside the block."""
    before = numba.get_num_threads()
    numba.set_num_threads(max(1, min(n, numba.config.NUMBA_NUM_THREADS)))  # type: ignore[attr-defined]
    try:
        yield
    finally:
        numba.set_num_threads(before)


def all_threads() -> int:
    """numba's maximum thread count."""
    return int(numba.config.NUMBA_NUM_THREADS)  # type: ignore[attr-defined]


def cpu_seconds() -> float:
    """User and system CPU seconds of this process so far."""
    r = os.times()
    return r.user + r.system
