"""What every run writes beside its results so it can be repeated exactly."""

from __future__ import annotations

import platform
import time
from pathlib import Path
from typing import Any

import numpy as np

from crestrl import __version__, numerics
from crestrl.config import Config
from crestrl.io import atomic

__all__ = ["cpu_name", "environment_info", "write_run_metadata"]


def cpu_name() -> str:
    """The CPU's model name (``/proc/cpuinfo``), else what ``platform`` knows."""
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as fh:
            for line in fh:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def environment_info() -> dict[str, Any]:
    """Versions recorded beside every run, and the CPU: training is bit-exact only on the same
    instruction set (float32 products round differently on another; docs/results/README.md).
    ``cpu_target`` is the CPU numba compiles for (LLVM's name, e.g. ``znver3``; ``generic`` in
    portable mode), ``numerics`` the mode (:func:`crestrl.numerics.describe`)."""
    import llvmlite.binding
    import numba

    return {
        "crestrl": __version__,
        "python": platform.python_version(),
        "numpy": np.__version__,
        "numba": numba.__version__,
        "platform": platform.platform(),
        "cpu": cpu_name(),
        "cpu_target": str(
            numba.config.CPU_NAME  # type: ignore[attr-defined]
            or llvmlite.binding.get_host_cpu_name()
        ),
        "numerics": numerics.describe(),
    }


def write_run_metadata(directory: Path, config: Config, **extra: Any) -> None:
    """Write ``config.toml`` (resolved, seed included) and ``run.json``."""
    atomic.write_text(directory / "config.toml", config.to_toml(), inside=directory)
    atomic.write_json(
        directory / "run.json",
        {
            "seed": config.seed,
            "scenario": config.scenario.name,
            "created": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
            "environment": environment_info(),
            **extra,
        },
        inside=directory,
    )
