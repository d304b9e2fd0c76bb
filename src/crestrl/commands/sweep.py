"""``crestrl sweep``: train and evaluate every combination of a grid."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from crestrl.cli import (
    MAX_SWEEP_SEEDS,
    add_ray_args,
    add_set_arg,
    episodes_type,
    int_in,
    jobs_type,
    seed_type,
    shared_options,
)
from crestrl.commands.common import study_numerics
from crestrl.errors import CrestrlError

__all__ = ["add_parser", "run"]


def add_parser(sub: Any) -> None:
    """Add ``sweep`` to the subparsers ``sub``."""
    sw = sub.add_parser(
        "sweep",
        parents=[
            shared_options(
                force="start over: delete what DIR holds (finished runs included)",
                seed=(None, "root seed the run seeds are spawned from (default: the config's)"),
            )
        ],
        help="train and evaluate every combination of a grid of config values, K seeds each",
        description="Train and evaluate CONFIG for every combination of the --grid values, "
        "with K seeds each (spawned from the root seed with numpy's SeedSequence). Each run is "
        "a normal run directory DIR/runs/cCCC_sSS with its resolved config and evaluation; "
        "DIR/sweep.csv has one row per run, DIR/sweep.md the mean and spread over seeds and "
        "DIR/sweep.png each metric against each swept key. Running the same command again "
        "(or --resume) continues a killed sweep without redoing finished runs. See "
        "docs/distributed.md.",
    )
    sw.add_argument(
        "config",
        metavar="CONFIG",
        nargs="?",
        help="a scenario TOML file or a bundled scenario name; omit with --resume",
    )
    add_set_arg(sw, "--set train.total_env_steps=200000")
    sw.add_argument(
        "--grid",
        action="append",
        default=[],
        metavar="SECTION.KEY=V1,V2,...",
        help="values of one config key to sweep (TOML syntax, bare words allowed); repeatable, "
        "every combination runs, e.g. --grid leaders.w_local=0,0.5,1",
    )
    sw.add_argument(
        "--seeds",
        type=int_in(1, MAX_SWEEP_SEEDS),
        default=1,
        metavar="K",
        help="seeds per combination (1)",
    )
    sw.add_argument("--out", type=Path, required=True, metavar="DIR", help="sweep directory")
    sw.add_argument(
        "--resume",
        action="store_true",
        help="continue the sweep in DIR (CONFIG and --grid may then be left out)",
    )
    sw.add_argument(
        "--eval-episodes",
        type=episodes_type,
        default=1000,
        help="evaluation episodes of every run (1000)",
    )
    sw.add_argument(
        "--eval-seed", type=seed_type, default=2020, help="seed of the evaluation starts (2020)"
    )
    sw.add_argument(
        "--executor",
        choices=("local", "ray"),
        default="local",
        help="local: a pool of --jobs processes (default); ray: Ray Tune trials on an embedded "
        "Ray or on the cluster at --address (needs the 'ray' extra)",
    )
    sw.add_argument(
        "--jobs",
        type=jobs_type,
        default=None,
        metavar="N",
        help="runs at once with --executor local (default: the CPUs / the CPUs a run uses)",
    )
    add_ray_args(sw, listen=True)


def run(args: argparse.Namespace) -> int:
    """``crestrl sweep``: check ``args`` (one line, exit 2, before any work), then run."""
    from crestrl.commands.runs import sweep_command
    from crestrl.config import load_config
    from crestrl.experiments.executors import LocalExecutor, available_cpus, make_executor
    from crestrl.experiments.sweep import make_spec, plan_sweep, prepare_out

    spec = None
    if args.config is None:
        if not args.resume:
            raise CrestrlError("sweep needs CONFIG and --grid KEY=V1,V2,... (or --resume)")
        if args.grid or args.overrides or args.seed is not None:
            raise CrestrlError("--resume without CONFIG takes no --grid, --set or --seed")
    else:
        overrides = list(args.overrides)
        if args.seed is not None:
            overrides.append(f"seed={args.seed}")
        spec = make_spec(
            load_config(args.config, overrides),
            args.grid,
            seeds=args.seeds,
            eval_episodes=args.eval_episodes,
            eval_seed=args.eval_seed,
            source=str(args.config),
        )
        plan_sweep(spec)  # every combination validated before DIR is looked at
    study_numerics(spec, args.out, "sweep.json", args, f"sweep into {args.out}")
    # Built once, before DIR is looked at: its options are checked here.
    executor = make_executor(
        args.executor,
        jobs=args.jobs,
        address=args.address,
        listen=args.listen,
        all_interfaces=args.listen_all_interfaces,
    )
    spec = prepare_out(args.out, spec, force=args.force, resume=args.resume)
    if isinstance(executor, LocalExecutor) and args.jobs is None:
        # as many runs at once as the CPUs hold, each with the CPUs its config uses
        executor.jobs = max(1, available_cpus() // max(t.cpus for t in plan_sweep(spec)))
    return sweep_command(spec, args.out, executor, force=args.force, progress=not args.quiet)
