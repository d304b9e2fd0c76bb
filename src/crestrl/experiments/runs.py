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
    c3a_every: int = 0,
    force: bool = False,
    progress: bool = True,
    command: list[str] | None = None,
) -> dict[str, Any]:
    """Simulate and write a complete run directory; returns the summary.

    ``c3a_every``: store the C3a field every this many frames in the saved trajectories (see
    :func:`~crestrl.experiments.simulate.simulate`; 0: none).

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
            c3a_every=c3a_every,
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


def _fmt(value: float | None, spec: str = ".2f") -> str:
    return "n/a" if value is None else format(value, spec)


def _progress_bar(total: int, desc: str, enabled: bool) -> tqdm[Any]:
    return tqdm(total=total, desc=desc, unit="step", unit_scale=True, disable=not enabled)


def train_command(
    config: Config | None,
    out: Path,
    *,
    resume: bool = False,
    force: bool = False,
    progress: bool = True,
    command: list[str] | None = None,
    existing: bool = False,
) -> int:
    """``crestrl train``: create (or continue) a run directory and train into it.

    ``existing``: ``out`` was prepared by the caller (metadata written) and is used as is.
    """
    import shutil

    from crestrl.config import load_config
    from crestrl.errors import CrestrlError
    from crestrl.experiments.train import train_run

    if resume:
        if not (out / "config.toml").is_file():
            raise CrestrlError(f"{out} is not a run directory (no config.toml); nothing to resume")
        if not (out / "checkpoint" / "state.json").is_file():
            raise CrestrlError(f"{out} has no checkpoint/ yet; start it again with --force")
        config = load_config(out / "config.toml")
    elif not existing:
        assert config is not None
        if out.exists() and force:
            shutil.rmtree(out) if out.is_dir() else out.unlink()
        out.mkdir(parents=True, exist_ok=True)
        write_run_metadata(out, config, command=command, kind="train")
    assert config is not None
    tc = config.train
    bar = _progress_bar(tc.total_env_steps, config.scenario.name, progress)
    seen = [0]

    def tick(trainer: Any) -> None:
        c = trainer.c
        bar.update(c.env_steps - seen[0])
        seen[0] = c.env_steps
        logs = trainer.last_logs
        bar.set_postfix(
            episodes=c.episodes,
            sps=f"{logs.get('charts/steps_per_second', float('nan')):.0f}",
            arrival=f"{logs.get('charts/arrival_steps', float('nan')):.1f}",
        )

    with bar:
        if resume:
            print(f"resuming {out} from its last checkpoint")
        trainer = train_run(config, out, resume=resume, progress=tick)
        bar.update(trainer.c.env_steps - seen[0])
    print(
        f"trained {config.scenario.name}: {trainer.c.env_steps} env steps, "
        f"{trainer.c.episodes} episodes, {trainer.c.wall_seconds / 60:.1f} min -> {out / 'final'}"
    )
    return 0


def evaluate_command(
    run: Path,
    out: Path,
    *,
    episodes: int,
    seed: int,
    force: bool = False,
    progress: bool = True,
    shown_as: Path | None = None,
) -> int:
    """``crestrl evaluate``: compare a run's learned policy with the agent-based model.

    ``shown_as``: the path to print for ``out`` (when ``out`` is inside a staging directory).
    """
    from crestrl.config import load_config
    from crestrl.experiments.evaluate import evaluate_agents, write_evaluation_figures
    from crestrl.experiments.train import load_agents

    config = load_config(run / "config.toml")
    agents = load_agents(run)
    bar = tqdm(total=episodes, desc="evaluate", unit="ep", disable=not progress)
    with bar:
        result = evaluate_agents(
            config,
            agents,
            episodes,
            seed,
            target=config.train.use_target_actor,
            progress=lambda k, ep: bar.update(1),
        )
    arrays = ("grid_points", "learned_directions", "gradient_directions")
    summary = {k: v for k, v in result.items() if k not in arrays}
    summary["actor"] = "target" if config.train.use_target_actor else "online"
    with staged_run_dir(out, force=force) as stage:
        atomic.write_json(stage / "summary.json", summary)
        atomic.write_csv(
            stage / "arrivals.csv",
            ["episode", "arrival_step", "baseline_arrival_step"],
            [
                (k, a, b)
                for k, (a, b) in enumerate(
                    zip(result["arrival_steps"], result["baseline_arrival_steps"], strict=True)
                )
            ],
        )
        if "grid_points" in result:
            rows = np.concatenate([result[k] for k in arrays], axis=1).tolist()
            atomic.write_csv(
                stage / "directions.csv",
                ["x", "y", "learned_dx", "learned_dy", "gradient_dx", "gradient_dy"],
                rows,
            )
        write_evaluation_figures(result, stage)
    line = (
        f"mean arrival {_fmt(summary['mean_arrival_steps'])} vs agent-based "
        f"{_fmt(summary['baseline_mean_arrival_steps'])} steps, Mann-Whitney p = "
        f"{_fmt(summary['mannwhitney_p'], '.3g')}, arrived {summary['arrived_fraction']:.4f}"
    )
    if "direction_error_deg" in summary:
        line = f"direction error {summary['direction_error_deg']:.2f} deg; " + line
    print(line)
    where = shown_as if shown_as is not None else out
    print(f"summary: {where / 'summary.json'}; figures: {where}")
    return 0
