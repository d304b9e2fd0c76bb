"""``crestrl simulate``: the agent-based model (or a random policy) on a scenario."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from crestrl.cli import (
    CONFIG_SEED_HELP,
    MAX_EPISODES,
    add_config_args,
    episodes_type,
    int_in,
    shared_options,
)
from crestrl.commands.common import check_out, command_line, use_numerics
from crestrl.errors import CrestrlError

__all__ = ["add_parser", "run"]

#: What simulate never honours: it runs on the paper's C3a fields (docs/model/cheap-fields.md 2.18),
#: so the cheap schemes and their settings are refused rather than dropped.
_CHEAP_FIELD_KEYS = frozenset(
    {
        "c3a.scheme",
        "c3a.coarse_spacing",
        "c3a.coarse_substeps",
        "c3a.window_half_width",
        "c3a.window_substeps",
    }
)


def add_parser(sub: Any) -> None:
    """Add ``simulate`` to the subparsers ``sub``."""
    sim = sub.add_parser(
        "simulate",
        parents=[
            shared_options(
                force="replace OUT if it exists (only once the run is done)",
                seed=(None, CONFIG_SEED_HELP),
            )
        ],
        help="run a rule-based policy for many episodes and write arrivals and trajectories",
        description="Run the agent-based model (or a random policy) on a scenario. Writes "
        "OUT/config.toml (resolved, with the seed), OUT/run.json, OUT/summary.json, "
        "OUT/arrivals.csv and, for the first K episodes, OUT/trajectories/episode_XXXX.npz "
        "and .extxyz (OVITO/ASE).",
    )
    add_config_args(sim)
    sim.add_argument(
        "--policy",
        choices=("gradient", "random"),
        default="gradient",
        help="gradient: the agent-based model (paper's theoretical solution); random: uniform "
        "random directions (default: gradient)",
    )
    sim.add_argument(
        "--episodes", type=episodes_type, default=100, help="number of episodes (default 100)"
    )
    sim.add_argument("--out", type=Path, required=True, help="output directory (must not exist)")
    sim.add_argument(
        "--save-trajectories",
        type=int_in(0, MAX_EPISODES),
        default=0,
        metavar="K",
        help="save full trajectories of the first K episodes (default 0)",
    )
    sim.add_argument(
        "--c3a-every",
        type=int_in(0, MAX_EPISODES),
        default=0,
        metavar="K",
        help="store the C3a field in the saved trajectories every K frames, for videos "
        "(0 = none, default; 51 x 51 nodes, about 10 KB a stored frame)",
    )


def run(args: argparse.Namespace) -> int:
    """``crestrl simulate``: check ``args`` (one line, exit 2, before any work), then run."""
    from crestrl.commands.runs import write_simulation
    from crestrl.config import check_memory, load_config
    from crestrl.experiments.simulate import DEFAULT_BATCH

    overrides = list(args.overrides)
    if args.seed is not None:
        overrides.append(f"seed={args.seed}")
    config = load_config(args.config, overrides)
    use_numerics(config.numerics.portable, args, f"simulate {args.config}")
    for text in args.overrides:
        key = text.partition("=")[0].strip()
        if key in _CHEAP_FIELD_KEYS and (key != "c3a.scheme" or config.c3a.scheme != "paper"):
            raise CrestrlError(
                f"--set {text}: simulate always runs on the paper's C3a fields; the cheap "
                "schemes are for training (train.paper_fields_fraction)"
            )
    if args.save_trajectories > args.episodes:
        raise CrestrlError(
            f"--save-trajectories {args.save_trajectories} exceeds --episodes {args.episodes}"
        )
    if args.c3a_every and not args.save_trajectories:
        raise CrestrlError("--c3a-every needs --save-trajectories K (it stores into them)")
    if args.c3a_every and not config.c3a.enabled:
        raise CrestrlError(
            f"--c3a-every: scenario {config.scenario.name!r} has no C3a field (c3a.enabled = false)"
        )
    check_memory(
        config,
        f"simulate --episodes {args.episodes}",
        worlds=min(DEFAULT_BATCH, args.episodes),
        episodes=args.episodes,
        saved_trajectories=args.save_trajectories,
    )
    check_out(args.out, args.force)
    summary = write_simulation(
        config,
        policy=args.policy,
        episodes=args.episodes,
        out=args.out,
        save_trajectories=args.save_trajectories,
        c3a_every=args.c3a_every,
        force=args.force,
        progress=not args.quiet,
        command=command_line(),
    )
    mean = summary["mean_arrival_steps"]
    mean_text = f"{mean:.2f}" if isinstance(mean, float) else "n/a"
    n = summary["episodes"]
    episodes = f"{n} episode{'' if n == 1 else 's'}"
    print(
        f"{episodes} of {config.scenario.name} ({args.policy}): mean arrival {mean_text} "
        f"steps, arrived fraction {summary['arrived_fraction']:.3f} -> {args.out}"
    )
    return 0
