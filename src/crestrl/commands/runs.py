"""The bodies of ``crestrl simulate``, ``render``, ``train`` and ``evaluate``: run directories,
their locks, what is written into them and what is printed."""

from __future__ import annotations

import math
import os
import zipfile
from contextlib import nullcontext
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from crestrl.config import Config
from crestrl.experiments.metadata import write_run_metadata
from crestrl.experiments.simulate import EpisodeResult, simulate
from crestrl.io import atomic
from crestrl.io.rundir import claim_run_dir, mark_output, remove_output, staged_run_dir
from crestrl.io.trajectory import Trajectory, save_npz, write_extxyz
from crestrl.policies import make_policy

__all__ = [
    "load_trajectory_input",
    "render_command",
    "run_trajectory_files",
    "save_run_trajectory",
    "write_simulation",
]

#: Where a run keeps its saved trajectories: RUN/trajectories/episode_0000.npz (and .extxyz).
TRAJECTORY_DIR = "trajectories"
_EPISODE_STEM = "episode_{:04d}"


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
    interrupted run leaves ``out`` as it was. ``out`` is locked before the simulation starts,
    so a second writer is refused at once rather than after the work.
    """
    with claim_run_dir(out, force=force):
        return _write_simulation(
            config,
            policy=policy,
            episodes=episodes,
            out=out,
            save_trajectories=save_trajectories,
            c3a_every=c3a_every,
            force=force,
            progress=progress,
            command=command,
        )


def _write_simulation(
    config: Config,
    *,
    policy: str,
    episodes: int,
    out: Path,
    save_trajectories: int,
    c3a_every: int,
    force: bool,
    progress: bool,
    command: list[str] | None,
) -> dict[str, Any]:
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
            for i, (s, y) in enumerate(zip(ep.arrival_steps, ep.arrival_heights, strict=True)):
                rows.append((k, i, kinds[i], s, y))
        columns = ["episode", "cell", "kind", "arrival_step", "arrival_y"]
        atomic.write_csv(stage / "arrivals.csv", columns, rows)
        for k, ep in enumerate(result.episodes[:save_trajectories]):
            assert ep.trajectory is not None
            save_run_trajectory(stage, k, ep.trajectory)
    return summary


def save_run_trajectory(run: Path, episode: int, traj: Trajectory) -> Path:
    """Write episode ``episode``'s trajectory where :func:`run_trajectory_files` finds it:
    ``run/trajectories/episode_XXXX.npz`` and ``.extxyz``; returns the ``.npz`` path."""
    stem = run / TRAJECTORY_DIR / _EPISODE_STEM.format(episode)
    stem.parent.mkdir(exist_ok=True)
    save_npz(traj, stem.with_suffix(".npz"))
    write_extxyz(traj, stem.with_suffix(".extxyz"))
    return stem.with_suffix(".npz")


def run_trajectory_files(run: Path) -> dict[int, Path]:
    """The saved trajectories of a run directory (or of its ``trajectories/`` folder itself),
    by episode index; empty when there are none."""
    folder = run / TRAJECTORY_DIR if (run / TRAJECTORY_DIR).is_dir() else run
    found = {}
    for path in folder.glob("episode_*.npz"):
        index = path.stem.removeprefix("episode_")
        if index.isdigit() and path.is_file():
            found[int(index)] = path
    return dict(sorted(found.items()))


def load_trajectory_input(path: Path) -> Any:
    """The trajectory in ``path``, or a one-line :class:`~crestrl.errors.CrestrlError` saying
    why it cannot be read (not a zip archive, not a crestrl trajectory, broken)."""
    from crestrl.errors import CrestrlError
    from crestrl.io.trajectory import load_npz

    if not zipfile.is_zipfile(path):
        # Checked first: np.load takes any other file for a pickle and says so, which misleads.
        raise CrestrlError(
            f"{path} is not a crestrl trajectory file (the .npz files written by `crestrl "
            "simulate --save-trajectories K`)"
        )
    try:
        return load_npz(path)
    except (ValueError, OSError, KeyError, EOFError, zipfile.BadZipFile) as exc:
        # What np.load raises for files that are not .npz (ValueError, OSError), broken zip
        # archives (BadZipFile, EOFError) and archives without our arrays (KeyError).
        text = " ".join(str(exc).split())
        if text.startswith(str(path)):
            raise CrestrlError(text) from None
        raise CrestrlError(f"{path} is not a readable crestrl trajectory file ({text})") from None


def _run_config(run: Path) -> Any:
    from crestrl.config import load_config

    cfg = run / "config.toml"
    return load_config(cfg) if cfg.is_file() else None


def render_command(
    inputs: list[Path],
    out: Path,
    *,
    episodes: list[int | str] | None = None,
    fps: float = 30.0,
    stride: int = 1,
    pixels: int = 480,
    field: str = "auto",
    columns: int | None = None,
    force: bool = False,
    progress: bool = True,
) -> int:
    """``crestrl render``: one video of one or more trajectories (side by side when several).

    Each input is a trajectory ``.npz`` or a run directory written by ``crestrl simulate``
    (its first saved episode, or those named in ``episodes``; ``"all"`` for every one). Every
    check happens before anything is written; the video is written atomically.
    """
    from crestrl.drawing.video import render_many, video_format
    from crestrl.errors import CrestrlError, OutputExistsError

    video_format(out)
    if out.is_dir():
        raise CrestrlError(f"output {out} is a directory; give a file name ending in .mp4 or .gif")
    if os.path.lexists(out) and not force:
        raise OutputExistsError(f"output file {out} already exists; pass --force to replace it")
    panels: list[tuple[Path, str, Any]] = []  # (trajectory file, title, run config or None)
    for item in inputs:
        if not os.path.lexists(item):
            raise CrestrlError(f"{item} does not exist")
        if item.is_dir():
            files = run_trajectory_files(item)
            if not files:
                raise CrestrlError(
                    f"{item} holds no trajectories (trajectories/episode_XXXX.npz); save some "
                    "with `crestrl simulate ... --save-trajectories K`"
                )
            wanted = episodes or [next(iter(files))]
            chosen = list(files) if "all" in wanted else [int(k) for k in wanted]
            run = item.parent if item.name == TRAJECTORY_DIR else item
            config = _run_config(run)
            for k in chosen:
                if k not in files:
                    raise CrestrlError(
                        f"{item} has no trajectory of episode {k}; saved episodes: "
                        f"{', '.join(map(str, files))}"
                    )
                panels.append((files[k], f"{run.resolve().name}: episode {k}", config))
        else:
            if episodes:
                raise CrestrlError(f"--episode selects from run directories; {item} is a file")
            # A file inside RUN/trajectories/ can use the run's config for Sdf1.
            parent = item.parent
            config = _run_config(parent.parent) if parent.name == TRAJECTORY_DIR else None
            panels.append((item, item.stem, config))
    trajs = [load_trajectory_input(path) for path, _, _ in panels]
    for (path, _, config), traj in zip(panels, trajs, strict=True):
        # Checked here too, to name the input that lacks the field.
        if field == "c3a" and traj.c3a is None:
            raise CrestrlError(
                f"{path} holds no C3a frames (save them with `crestrl simulate --c3a-every K`); "
                "choose --field sdf1 or none"
            )
        if field == "sdf1" and traj.sdf1 is None and config is None:
            raise CrestrlError(f"{path} stores no Sdf1 field and no run config.toml was found")
    out.parent.mkdir(parents=True, exist_ok=True)
    info = render_many(
        trajs,
        out,
        titles=[title for _, title, _ in panels],
        configs=[config for _, _, config in panels],
        columns=columns,
        fps=fps,
        stride=stride,
        pixels=pixels,
        field=field,  # type: ignore[arg-type]
        progress=progress,
    )
    print(
        f"{info.frames} frames ({info.width} x {info.height}) in {info.seconds:.1f} s "
        f"({info.frames_per_second:.0f} frames/s) -> {out}"
    )
    return 0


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
    shown_as: Path | None = None,
) -> int:
    """``crestrl train``: create (or continue) a run directory and train into it.

    ``existing``: ``out`` was prepared by the caller (metadata written) and is used as is.
    ``shown_as``: the path to print for ``out`` (when ``out`` is inside a staging directory).
    Unless ``existing``, ``out`` is locked for the whole run, before anything is written.
    """
    # an existing out belongs to the caller, which holds the lock of the directory it writes
    claim = nullcontext() if existing else claim_run_dir(out, force=force, check=not resume)
    with claim:
        return _train_command(
            config,
            out,
            resume=resume,
            force=force,
            progress=progress,
            command=command,
            existing=existing,
            shown_as=shown_as,
        )


def _train_command(
    config: Config | None,
    out: Path,
    *,
    resume: bool,
    force: bool,
    progress: bool,
    command: list[str] | None,
    existing: bool,
    shown_as: Path | None,
) -> int:
    from crestrl.experiments.evaluate import quick_evaluation
    from crestrl.training.trainer import resume_config, train_run

    if resume:
        config = resume_config(out)  # resolved once, here: train_run trains with this one
    elif not existing:
        assert config is not None
        if force:
            remove_output(out)  # only what crestrl wrote (checked again under the lock)
        out.mkdir(parents=True, exist_ok=True)
        mark_output(out)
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

    def resumed(trainer: Any) -> None:
        bar.write(f"resuming {out} from env step {trainer.c.env_steps}")

    with bar:
        evaluate = quick_evaluation(config) if config.train.eval_every else None
        trainer = train_run(
            config, out, resume=resume, progress=tick, evaluate=evaluate, resumed=resumed
        )
        bar.update(trainer.c.env_steps - seen[0])
    print(
        f"trained {config.scenario.name}: {trainer.c.env_steps} env steps, "
        f"{trainer.c.episodes} episodes, {trainer.c.wall_seconds / 60:.1f} min -> "
        f"{(shown_as if shown_as is not None else out) / 'final'}"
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
    ``out`` is locked before the evaluation starts.
    """
    with claim_run_dir(out, force=force):
        return _evaluate_command(
            run,
            out,
            episodes=episodes,
            seed=seed,
            force=force,
            progress=progress,
            shown_as=shown_as,
        )


def _evaluate_command(
    run: Path,
    out: Path,
    *,
    episodes: int,
    seed: int,
    force: bool,
    progress: bool,
    shown_as: Path | None,
) -> int:
    from crestrl.config import load_config
    from crestrl.experiments.evaluate import (
        DIRECTION_ARRAYS,
        evaluate_agents,
        write_evaluation_figures,
        write_evaluation_tables,
    )
    from crestrl.training.actors import load_agents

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
    summary = {k: v for k, v in result.items() if k not in DIRECTION_ARRAYS}
    summary["actor"] = "target" if config.train.use_target_actor else "online"
    with staged_run_dir(out, force=force) as stage:
        atomic.write_json(stage / "summary.json", summary)
        write_evaluation_tables(result, stage)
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


def sweep_command(
    spec: Any,
    out: Path,
    executor: Any,
    *,
    force: bool = False,
    progress: bool = True,
) -> int:
    """``crestrl sweep``: run the missing runs of ``spec`` into ``out`` and aggregate them."""
    from crestrl.experiments.sweep import run_sweep

    bar: list[tqdm[Any]] = []
    combos = math.prod(len(a.values) for a in spec.grid)

    def start(total: int, skipped: int) -> None:
        from crestrl.experiments.executors import describe

        where = describe(executor)
        print(
            f"sweep: {total} runs ({combos} combinations x {spec.seeds} seeds); {skipped} "
            f"finished before (skipped), {total - skipped} to run ({where})"
        )
        bar.append(tqdm(total=total - skipped, desc="sweep", unit="run", disable=not progress))

    def done(result: Any) -> None:
        bar[0].update(1)

    try:
        outcome = run_sweep(spec, out, executor, force=force, on_done=done, on_start=start)
    finally:
        for b in bar:
            b.close()
    print(
        f"{outcome.ran} runs done in {outcome.seconds:.1f} s, {outcome.skipped} finished "
        f"before; {outcome.runs} runs on {len(outcome.nodes)} node(s) -> "
        f"{', '.join(str(p) for p in outcome.written)}"
    )
    return 0


def distributed_train_command(
    config: Config,
    out: Path,
    *,
    workers: int,
    address: str | None = None,
    deterministic: bool = False,
    force: bool = False,
    progress: bool = True,
    command: list[str] | None = None,
) -> int:
    """``crestrl train --rollout-workers N``: the learner here, N rollout actors on Ray."""
    from crestrl.experiments.evaluate import quick_evaluation
    from crestrl.experiments.executors import available_cpus, ray_session
    from crestrl.training.rollouts import train_distributed, worker_cpus

    need = workers * worker_cpus(config)
    # An embedded Ray gets a CPU for every worker, even if they share the cores (as measured).
    cpus = None if address is not None else max(available_cpus(), need)
    with claim_run_dir(out, force=force), ray_session(address=address, num_cpus=cpus) as ray:
        have = int(ray.cluster_resources().get("CPU", 0))
        if have < need:
            from crestrl.errors import CrestrlError

            raise CrestrlError(
                f"--rollout-workers {workers} need {need} CPUs; the Ray cluster has {have}"
            )
        if force:
            remove_output(out)  # only what crestrl wrote (checked again under the lock)
        out.mkdir(parents=True, exist_ok=True)
        mark_output(out)
        write_run_metadata(
            out,
            config,
            command=command,
            kind="train",
            rollout_workers=workers,
            deterministic=deterministic,
        )
        bar = _progress_bar(config.train.total_env_steps, config.scenario.name, progress)
        seen = [0]

        def tick(trainer: Any) -> None:
            bar.update(trainer.c.env_steps - seen[0])
            seen[0] = trainer.c.env_steps
            sps = trainer.last_logs.get("charts/steps_per_second", float("nan"))
            bar.set_postfix(episodes=trainer.c.episodes, sps=f"{sps:.0f}")

        with bar:
            evaluate = quick_evaluation(config) if config.train.eval_every else None
            trainer = train_distributed(
                config,
                out,
                workers=workers,
                deterministic=deterministic,
                progress=tick,
                evaluate=evaluate,
            )
    c = trainer.c
    print(
        f"trained {config.scenario.name} with {workers} rollout workers: {c.env_steps} env "
        f"steps ({c.env_steps / max(c.wall_seconds, 1e-9):.0f}/s), {c.episodes} episodes, "
        f"{sum(a.updates for a in trainer.agents.values())} updates, "
        f"{c.wall_seconds / 60:.1f} min -> {out / 'final'}"
    )
    return 0
