"""Thread counts of numba, torch and OpenMP, set together from the CPUs a job was given."""

from __future__ import annotations

import importlib.util
import os
import sys

__all__ = ["cpu_limit", "limit_threads"]

# The CPUs limit_threads last gave this process (None: never called).
_CPUS: int | None = None


def limit_threads(cpus: int) -> None:
    """Let numba, torch and OpenMP use ``cpus`` threads in this process (and its children).

    A job given one CPU that runs numba's parallel kernels or torch on every core of the node
    slows every other job on it; this also makes a job's thread counts, hence its numbers,
    the same on every executor.
    """
    global _CPUS
    n = max(1, int(cpus))
    _CPUS = n
    os.environ["OMP_NUM_THREADS"] = str(n)
    import numba

    numba.set_num_threads(min(n, numba.config.NUMBA_NUM_THREADS))  # type: ignore[attr-defined]
    if "torch" in sys.modules or importlib.util.find_spec("torch") is not None:
        import torch

        torch.set_num_threads(n)


def cpu_limit() -> int | None:
    """The CPUs :func:`limit_threads` last gave this process, or None when it never ran.

    The simulator's automatic thread count (``train.sim_threads = 0``) stays within it, so a
    job given one CPU trains on one numba thread rather than on every core.
    """
    return _CPUS
