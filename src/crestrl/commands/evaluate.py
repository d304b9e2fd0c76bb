"""``crestrl evaluate``: a trained run against the agent-based model."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from crestrl.cli import add_pretrained_args, episodes_type, shared_options
from crestrl.commands.common import check_out, pretrained_set, use_numerics
from crestrl.errors import CrestrlError

__all__ = ["add_parser", "run"]


def add_parser(sub: Any) -> None:
    """Add ``evaluate`` to the subparsers ``sub``."""
    ev = sub.add_parser(
        "evaluate",
        parents=[
            shared_options(
                force="replace an existing OUT", seed=(2020, "seed of the starts (2020)")
            )
        ],
        help="evaluate a trained run against the agent-based model (Fig. 4 and S1)",
        description="Evaluate RUN's final networks: direction error against the Sdf1 gradient "
        "on a 20 x 20 grid, and arrival steps of the learned policy and of the agent-based "
        "model from the same starts (two-sided Mann-Whitney U). Writes OUT/summary.json, "
        "OUT/arrivals.csv, OUT/directions.csv and the figures (default OUT: RUN/eval).",
    )
    ev.add_argument(
        "run",
        metavar="RUN",
        type=Path,
        nargs="?",
        help="a run directory made by crestrl train (or an exported actor directory)",
    )
    ev.add_argument("--episodes", type=episodes_type, default=10000, help="episodes (10000)")
    ev.add_argument("--out", type=Path, default=None, help="output directory (RUN/eval)")
    add_pretrained_args(
        ev,
        "STAGE",
        "evaluate the shipped actors of STAGE (e.g. single_leader, "
        "or seed1/leaders_coa) instead of RUN; needs --out",
    )


def run(args: argparse.Namespace) -> int:
    """``crestrl evaluate``: check ``args`` (one line, exit 2, before any work), then run."""
    from crestrl.commands.runs import evaluate_command
    from crestrl.config import check_memory, load_config
    from crestrl.experiments.simulate import DEFAULT_BATCH

    if args.pretrained_dir is not None and args.pretrained is None:
        raise CrestrlError("--pretrained-dir needs --pretrained STAGE")
    if (args.run is None) == (args.pretrained is None):
        raise CrestrlError("evaluate needs RUN or --pretrained STAGE (one of them)")
    if args.pretrained is not None:
        if args.out is None:
            raise CrestrlError("--pretrained needs --out (the shipped actors are read-only)")
        args.run = pretrained_set(args).run(args.pretrained)
    out = args.out = args.out if args.out is not None else args.run / "eval"
    if not (args.run / "config.toml").is_file():
        raise CrestrlError(f"{args.run} is not a run directory (no config.toml)")
    config = load_config(args.run / "config.toml")
    use_numerics(config.numerics.portable, args, f"evaluate {args.run}")
    # The learned policy and the agent-based model each run every episode.
    check_memory(
        config,
        f"evaluate --episodes {args.episodes}",
        worlds=min(DEFAULT_BATCH, args.episodes),
        episodes=2 * args.episodes,
    )
    check_out(out, args.force)
    return evaluate_command(
        args.run,
        out,
        episodes=args.episodes,
        seed=args.seed,
        force=args.force,
        progress=not args.quiet,
    )
