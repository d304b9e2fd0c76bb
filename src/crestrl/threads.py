"""Thread counts of numba, torch and OpenMP, set together from the CPUs a job was given."""

from __future__ import annotations

import importlib.util
import os
import sys

__all__ = ["limit_threads"]


def limit_threads(cpus: int) -> None:
    """Let numba, torch and OpenMP use ``cpus`` threads in this process (and its children).

    A job given one CPU that runs numba's parallel kernels or torch on every core of the node
    slows every other job on it; this also makes a job's thread counts, hence its numbers,
    the same on every executor.
    """
    n = max(1, int(cpus))
    os.environ["OMP_NUM_THREADS"] = str(n)
    import numba

    numba.set_num_threads(min(n, numba.config.NUMBA_NUM_THREADS))  # type: ignore[attr-defined]
    if "torch" in sys.modules or importlib.util.find_spec("torch") is not None:
        import torch

        torch.set_num_threads(n)
