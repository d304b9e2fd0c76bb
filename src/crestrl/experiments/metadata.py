"""What every run writes beside its results so it can be repeated exactly."""

from __future__ import annotations

import platform
import time
from pathlib import Path
from typing import Any

import numpy as np

from crestrl import __version__
from crestrl.config import Config
from crestrl.io import atomic

__all__ = ["environment_info", "write_run_metadata"]


def environment_info() -> dict[str, str]:
    """Versions recorded beside every run."""
    import numba

    return {
        "crestrl": __version__,
        "python": platform.python_version(),
        "numpy": np.__version__,
        "numba": numba.__version__,
        "platform": platform.platform(),
    }


def write_run_metadata(directory: Path, config: Config, **extra: Any) -> None:
    """Write ``config.toml`` (resolved, seed included) and ``run.json``."""
    atomic.write_text(directory / "config.toml", config.to_toml())
    atomic.write_json(
        directory / "run.json",
        {
            "seed": config.seed,
            "scenario": config.scenario.name,
            "created": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
            "environment": environment_info(),
            **extra,
        },
    )
