"""Running ``crestrl bench``: the selected sections at one level, the machine they ran on, and
``bench.json`` and ``bench.md`` written into a staged directory."""

from __future__ import annotations

import importlib.metadata
import os
import platform
import sys
import time
from collections.abc import Sequence
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numba
import numpy as np

from crestrl import __version__
from crestrl.bench import collective, diffusion, scaling, timing, train, video
from crestrl.bench.markdown import render_markdown
from crestrl.bench.registry import REGISTRY, SECTIONS
from crestrl.bench.settings import LEVELS, Progress
from crestrl.errors import CrestrlError
from crestrl.experiments.metadata import cpu_name

__all__ = ["environment", "run_bench", "write_bench"]


def _version(dist: str) -> str | None:
    try:
        return importlib.metadata.version(dist)
    except importlib.metadata.PackageNotFoundError:
        return None


def _load() -> list[float] | None:
    try:
        return [round(x, 2) for x in os.getloadavg()]
    except (AttributeError, OSError):
        return None


def environment() -> dict[str, Any]:
    """Versions, CPU and thread settings of this run."""
    try:
        usable = len(os.sched_getaffinity(0))
    except AttributeError:
        usable = os.cpu_count() or 1
    return {
        "crestrl": __version__,
        "python": platform.python_version(),
        "numpy": np.__version__,
        "numba": numba.__version__,
        "torch": _version("torch"),
        "gymnasium": _version("gymnasium"),
        "pettingzoo": _version("pettingzoo"),
        "stable_baselines3": _version("stable-baselines3"),
        "platform": platform.platform(),
        "cpu": cpu_name(),
        "cpu_count": os.cpu_count(),
        "cpus_usable": usable,
        "numba_threads_max": timing.all_threads(),
        "numba_threading_layer": str(numba.config.THREADING_LAYER),  # type: ignore[attr-defined]
    }


def _progress_printer(enabled: bool) -> Progress:
    start = time.perf_counter()

    def say(message: str) -> None:
        if enabled:
            elapsed = time.perf_counter() - start
            print(f"[bench {elapsed:6.1f}s] {message}", file=sys.stderr, flush=True)

    return say


def run_bench(
    level: str = "full",
    *,
    only: Sequence[str] | None = None,
    progress: bool = True,
) -> dict[str, Any]:
    """Run the selected sections at ``level`` (a key of :data:`crestrl.bench.settings.LEVELS`);
    return bench.json's dict.

    Raises:
        CrestrlError: for an unknown level or section.
    """
    if level not in LEVELS:
        raise CrestrlError(f"unknown bench level {level!r}; expected one of {', '.join(LEVELS)}")
    chosen = list(SECTIONS) if not only else list(dict.fromkeys(only))
    unknown = [x for x in chosen if x not in SECTIONS]
    if unknown:
        raise CrestrlError(
            f"unknown bench section {unknown[0]!r}; expected some of {', '.join(SECTIONS)}"
        )
    settings = LEVELS[level]
    say = _progress_printer(progress)
    load_start = _load()
    started = time.perf_counter()
    sections: dict[str, Any] = {}
    summary: dict[str, Any] = {k: None for s in REGISTRY.values() for k in s.summary_keys}
    for name, section in REGISTRY.items():
        if name not in chosen:
            sections[name] = timing.skipped("not selected (--only)")
            continue
        say(f"{name}: start")
        t0 = time.perf_counter()
        result = section.run(settings, say)
        result["seconds"] = time.perf_counter() - t0
        summary.update(result.pop("summary", {}))
        sections[name] = result
        say(f"{name}: done in {result['seconds']:.1f} s")
    return {
        "format": "crestrl-bench-1",
        "level": level,
        "created": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
        "seconds": time.perf_counter() - started,
        **summary,
        "environment": {
            **environment(),
            "load_average_start": load_start,
            "load_average_end": _load(),
        },
        "settings": {
            **asdict(settings),
            "sections": chosen,
            "c3a": {
                "substeps": diffusion.C3A_SUBSTEPS,
                "sources": diffusion.C3A_SOURCES,
                "radius": diffusion.C3A_RADIUS,
            },
            "train_settings": list(train.TRAIN_SETTINGS),
            "sb3_settings": train.SB3_SETTINGS,
            "scaling_overrides": list(scaling.SCALING_OVERRIDES),
            "collective": {
                "setups": {k: list(v) for k, v in collective.C3A_SETUPS.items()},
                "training_setup": collective.TRAINING_SETUP,
                "train_overrides": list(collective.COLLECTIVE_TRAIN),
            },
            "video": {
                "pixels": video.VIDEO_PIXELS,
                "gif_stride": video.VIDEO_GIF_STRIDE,
                "matplotlib_stride": video.VIDEO_MPL_STRIDE,
            },
        },
        "sections": sections,
    }


def write_bench(
    out: Path,
    level: str = "full",
    *,
    only: Sequence[str] | None = None,
    force: bool = False,
    progress: bool = True,
    command: list[str] | None = None,
) -> dict[str, Any]:
    """Run :func:`run_bench` and write ``out/bench.json`` and ``out/bench.md``.

    The files are written into a staging directory that replaces ``out`` only at the end (see
    :func:`crestrl.io.rundir.staged_run_dir`), each file atomically.
    """
    from crestrl.io import atomic
    from crestrl.io.rundir import check_can_write, staged_run_dir

    check_can_write(out, force)  # before minutes of measuring
    result = run_bench(level, only=only, progress=progress)
    result["command"] = command
    with staged_run_dir(out, force=force) as stage:
        atomic.write_json(stage / "bench.json", result)
        atomic.write_text(stage / "bench.md", render_markdown(result))
    return result
