"""Run directories: what every run writes beside its results so it can be repeated exactly."""

from __future__ import annotations

import platform
import time
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from crestrl import __version__
from crestrl.config import Config
from crestrl.experiments.simulate import EpisodeResult, simulate
from crestrl.io import atomic
from crestrl.io.rundir import staged_run_dir
from crestrl.io.trajectory import save_npz, write_extxyz
from crestrl.policies import make_policy

__all__ = ["environment_info", "write_run_metadata", "write_simulation"]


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


def write_simulation(
    config: Config,
    *,
    policy: str,
    episodes: int,
    out: Path,
    save_trajectories: int = 0,
    force: bool = False,
    progress: bool = True,
    command: list[str] | None = None,
) -> dict[str, Any]:
    """Simulate and write a complete run directory; returns the summary.

    Everything is written into a staging directory that replaces ``out`` only at the end, so an
    interrupted run leaves ``out`` as it was.
    """
    bar = tqdm(total=episodes, desc=config.scenario.name, unit="ep", disable=not progress)
    recent: list[float] = []

    def tick(k: int, ep: EpisodeResult) -> None:
        done = [s for s in ep.arrival_steps if s is not None]
        if done:
            recent.append(float(np.mean(done)))
        bar.update(1)
        if recent:
            bar.set_postfix(mean_arrival=f"{np.mean(recent[-100:]):.1f}")

    with bar:
        result = simulate(
            config,
            lambda world: make_policy(policy, world.w_local),
            episodes,
            config.seed,
            save_trajectories=save_trajectories,
            progress=tick,
        )
    summary: dict[str, Any] = {
        "scenario": config.scenario.name,
        "policy": policy,
        "seed": config.seed,
        **result.summary(),
    }
    with staged_run_dir(out, force=force) as stage:
        write_run_metadata(
            stage,
            config,
            command=command,
            policy=policy,
            episodes=episodes,
            timing=result.timing(),
        )
        atomic.write_json(stage / "summary.json", summary)
        rows = []
        kinds = ["leader"] * config.leaders.count + ["follower"] * config.followers.count
        for k, ep in enumerate(result.episodes):
            for i, s in enumerate(ep.arrival_steps):
                rows.append((k, i, kinds[i], s))
        atomic.write_csv(stage / "arrivals.csv", ["episode", "cell", "kind", "arrival_step"], rows)
        if save_trajectories:
            (stage / "trajectories").mkdir()
            for k, ep in enumerate(result.episodes[:save_trajectories]):
                assert ep.trajectory is not None
                save_npz(ep.trajectory, stage / "trajectories" / f"episode_{k:04d}.npz")
                write_extxyz(ep.trajectory, stage / "trajectories" / f"episode_{k:04d}.extxyz")
    return summary
