"""``crestrl demo``, the main job of ``make demo``: a baseline simulation of the agent-based
model with a figure, then DDPG trained on ``single_leader`` and evaluated against it.

Layout of OUT (every folder with a ``config.toml`` is a run directory that ``crestrl render``
and ``crestrl evaluate`` accept):

- ``config.toml``, ``run.json``, ``summary.json``, ``demo.png`` and ``trajectories/
  episode_0000.npz`` (.extxyz): the agent-based model on ``single_leader``;
- ``leaders_cil/``, ``leaders_coa/``: one episode each from the same start, with its
  trajectory in ``trajectories/``;
- ``single_leader/``: the DDPG run, its evaluation in ``single_leader/eval/``.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

import numpy as np

from crestrl.cli import MAX_TRAIN_STEPS, episodes_type, int_in, shared_options
from crestrl.commands.common import check_out
from crestrl.commands.runs import (
    evaluate_command,
    save_run_trajectory,
    train_command,
)
from crestrl.config import load_config
from crestrl.drawing import figures
from crestrl.experiments.metadata import write_run_metadata
from crestrl.experiments.simulate import simulate
from crestrl.fields.gradient import gradient_at_reference, unit
from crestrl.io import atomic
from crestrl.io.rundir import staged_run_dir
from crestrl.policies import GradientPolicy
from crestrl.world import World

#: The demo's training budget: at 3 M env steps seed 0 gave 5.12 deg of direction error, above
#: the 5 deg that getting-started gives as the sign of a learned gradient; at 6 M seeds 0, 1, 2
#: gave 4.35, 4.14, 4.20 (docs/model/agents.md 2.9).
DEMO_TRAIN_STEPS = 6_000_000


def run_demo(
    out: Path,
    *,
    episodes: int = 200,
    seed: int = 0,
    force: bool = False,
    train_steps: int = DEMO_TRAIN_STEPS,
    eval_episodes: int = 2000,
    progress: bool = True,
) -> None:
    """The agent-based baseline (3.1, one 3.2 episode without and with CoA), then DDPG on
    ``single_leader`` for ``train_steps`` env steps, evaluated on ``eval_episodes`` starts."""
    single = load_config("single_leader", [f"seed={seed}"])
    print(f"[1/5] agent-based model, single_leader, {episodes} episodes")
    res = simulate(single, lambda w: GradientPolicy(w.w_local), episodes, seed, save_trajectories=1)
    summary = {"single_leader": res.summary()}
    steps = [s for e in res.arrival_steps for s in e if s is not None]

    trajs = {}
    configs = {}
    for k, name in enumerate(("leaders_cil", "leaders_coa")):
        print(f"[{k + 2}/5] agent-based model, {name}, one episode with trajectory")
        cfg = load_config(name, [f"seed={seed}"])
        # episode 0 of the same seed: the same initial configuration for both cases
        one = simulate(cfg, lambda w: GradientPolicy(w.w_local), 1, seed, save_trajectories=1)
        trajs[name] = one.episodes[0].trajectory
        configs[name] = cfg
        summary[name] = {
            "arrival_steps": one.episodes[0].arrival_steps,
            "steps": one.episodes[0].steps,
        }

    world = World(single)
    g = np.linspace(0.25, single.box.size - 0.25, 20)
    pts = np.array([(x, y) for y in g for x in g])
    dirs = unit(gradient_at_reference(world.sdf1, pts, single.grid.spacing, single.sdf1.boundary))
    fig, axes = figures.new_figure(4)
    figures.field_image(axes[0], np.asarray(world.sdf1), single.box.size, cmap="magma")
    figures.direction_map(axes[0], pts, dirs, "Sdf1 and its gradient directions (Fig. 4B)")
    figures.arrival_histogram(axes[1], [("agent-based model", steps)])
    axes[1].set_title(f"single_leader, {episodes} random starts (Fig. S1)")
    for ax, (name, traj) in zip(axes[2:], trajs.items(), strict=True):
        assert traj is not None
        title = "10 leaders, CIL + CoA" if name == "leaders_coa" else "10 leaders, CIL only"
        figures.trajectory_paths(ax, traj, title)
    fig.tight_layout()

    with staged_run_dir(out, force=force) as stage:
        write_run_metadata(stage, single, command=["crestrl", "demo"], episodes=episodes)
        atomic.write_json(stage / "summary.json", summary)
        run = stage / "single_leader"
        run.mkdir()
        cfg = load_config("single_leader", [f"seed={seed}", f"train.total_env_steps={train_steps}"])
        write_run_metadata(run, cfg, command=["crestrl", "demo"], kind="train")
        print(f"[4/5] DDPG on single_leader, {train_steps} env steps")
        train_command(cfg, run, progress=progress, existing=True, shown_as=out / "single_leader")
        print(f"[5/5] evaluation on {eval_episodes} starts against the agent-based model")
        evaluate_command(
            run,
            run / "eval",
            episodes=eval_episodes,
            seed=seed + 1,
            progress=progress,
            shown_as=out / "single_leader" / "eval",
        )
        figures.save_png(fig, stage / "demo.png")
        first = res.episodes[0].trajectory
        assert first is not None
        written = [save_run_trajectory(stage, 0, first)]
        for name, traj in trajs.items():
            assert traj is not None
            (stage / name).mkdir()
            write_run_metadata(stage / name, configs[name], command=["crestrl", "demo"], episodes=1)
            written.append(save_run_trajectory(stage / name, 0, traj))
    # Printed once the staging directory has become OUT: these paths exist now.
    mean = float(np.mean(steps)) if steps else float("nan")
    print(f"agent-based single_leader mean arrival {mean:.2f} steps over {len(steps)} arrivals")
    print(f"baseline figure: {out / 'demo.png'}; summary: {out / 'summary.json'}")
    shown = [out / p.relative_to(stage) for p in written]
    print(f"trajectories (.npz, .extxyz for OVITO): {', '.join(map(str, shown))}")
    ev = out / "single_leader" / "eval"
    print(
        f"DDPG: {out / 'single_leader' / 'final'}; evaluation: {ev / 'summary.json'}, "
        f"{ev / 'fig4_directions.png'}, {ev / 'figS1_arrival_steps.png'}"
    )
    print(
        f"videos: crestrl render {out} --out single_leader.mp4; crestrl render "
        f"{out / 'leaders_cil'} {out / 'leaders_coa'} --out cil_vs_coa.mp4"
    )


def add_parser(sub: Any) -> None:
    """Add ``demo`` to the subparsers ``sub``."""
    demo = sub.add_parser(
        "demo",
        parents=[
            shared_options(
                force="replace OUT if it exists",
                quiet="no progress bars",
                seed=(0, "root seed (default 0)"),
            )
        ],
        help="the main job of `make demo`: baseline, DDPG training and evaluation",
        description="Simulate the agent-based model (single_leader, and leaders_cil / "
        "leaders_coa from one start) with a figure, then train DDPG on single_leader for "
        "--train-steps env steps and evaluate it against the agent-based model (Fig. 4, S1).",
    )
    demo.add_argument("--out", type=Path, default=Path("runs/demo"), help="output directory")
    demo.add_argument("--episodes", type=episodes_type, default=200, help="episodes (default 200)")
    demo.add_argument(
        "--train-steps",
        type=int_in(1, MAX_TRAIN_STEPS),
        default=DEMO_TRAIN_STEPS,
        help="DDPG training budget in env steps (default 6,000,000: a few minutes)",
    )
    demo.add_argument(
        "--eval-episodes", type=episodes_type, default=2000, help="evaluation episodes (2000)"
    )


def run(args: argparse.Namespace) -> int:
    """``crestrl demo``: check ``args`` (one line, exit 2, before any work), then run."""
    from crestrl.config import check_memory
    from crestrl.experiments.simulate import DEFAULT_BATCH

    episodes = max(args.episodes, 2 * args.eval_episodes)
    check_memory(
        load_config("single_leader"),
        "demo",
        worlds=min(DEFAULT_BATCH, episodes),
        episodes=episodes,
        training=True,
    )
    check_out(args.out, args.force, hold=True)
    run_demo(
        args.out,
        episodes=args.episodes,
        seed=args.seed,
        force=args.force,
        train_steps=args.train_steps,
        eval_episodes=args.eval_episodes,
        progress=not args.quiet,
    )
    return 0
