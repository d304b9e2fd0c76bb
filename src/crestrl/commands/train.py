"""``crestrl train``: DDPG on a scenario, or ``--resume`` of a killed run."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from crestrl.cli import CONFIG_SEED_HELP, add_ray_args, add_set_arg, jobs_type, shared_options
from crestrl.commands.common import check_out, command_line, use_numerics
from crestrl.errors import CrestrlError

__all__ = ["add_parser", "run"]


def add_parser(sub: Any) -> None:
    """Add ``train`` to the subparsers ``sub``."""
    tr = sub.add_parser(
        "train",
        parents=[
            shared_options(force="replace an existing run directory", seed=(None, CONFIG_SEED_HELP))
        ],
        help="train DDPG agents on a scenario (checkpoints, CSV and TensorBoard logs)",
        description="Train one DDPG learner per cell type. RUN receives config.toml, run.json, "
        "progress.csv, episodes.csv, tb/ (TensorBoard), checkpoint/ (every "
        "train.checkpoint_every episodes, enough to continue exactly) and final/. "
        "`crestrl train --resume RUN` continues a killed run from its last checkpoint.",
    )
    tr.add_argument(
        "config",
        metavar="CONFIG",
        nargs="?",
        help="a scenario TOML file or a bundled name (e.g. single_leader); omit with --resume",
    )
    add_set_arg(tr, "--set train.total_env_steps=200000")
    tr.add_argument("--out", type=Path, help="run directory to create")
    tr.add_argument("--resume", type=Path, metavar="RUN", help="continue RUN from its checkpoint")
    tr.add_argument(
        "--rollout-workers",
        type=jobs_type,
        default=None,
        metavar="N",
        help="collect transitions with N Ray actors, each stepping train.n_worlds worlds with "
        "the latest actor weights, while this process learns (needs the 'ray' extra)",
    )
    tr.add_argument(
        "--deterministic",
        action="store_true",
        help="with --rollout-workers: rounds in lock step, so the same seed and N give the "
        "same run (slower: the learner waits for every worker)",
    )
    add_ray_args(tr, listen=False)


def run(args: argparse.Namespace) -> int:
    """``crestrl train``: check ``args`` (one line, exit 2, before any work), then run."""
    from crestrl.commands.runs import train_command

    distributed = args.rollout_workers is not None
    if not distributed and (args.address is not None or args.deterministic):
        raise CrestrlError("--address and --deterministic are options of --rollout-workers N")
    if args.resume is not None:
        if args.config or args.out or args.overrides or args.seed is not None or args.force:
            raise CrestrlError(
                "--resume RUN takes no CONFIG, --out, --set, --seed or --force: the run's own "
                "config.toml is used"
            )
        if distributed:
            raise CrestrlError(
                "--resume continues a run in this process; --rollout-workers starts new runs only"
            )
        _resume_numerics(args)
        return train_command(None, args.resume, resume=True, progress=not args.quiet)
    if distributed:
        from crestrl.experiments.executors import require_ray

        require_ray("--rollout-workers")
    if not args.config or args.out is None:
        raise CrestrlError("train needs CONFIG and --out RUN (or --resume RUN)")
    from crestrl.config import check_memory, load_config

    overrides = list(args.overrides)
    if args.seed is not None:
        overrides.append(f"seed={args.seed}")
    config = load_config(args.config, overrides)
    use_numerics(config.numerics.portable, args, f"train {args.config}")
    check_memory(config, "train", worlds=config.train.n_worlds, training=True)
    check_out(args.out, args.force)
    if distributed:
        from crestrl.commands.runs import distributed_train_command

        return distributed_train_command(
            config,
            args.out,
            workers=args.rollout_workers,
            address=args.address,
            deterministic=args.deterministic,
            force=args.force,
            progress=not args.quiet,
            command=command_line(),
        )
    return train_command(
        config, args.out, force=args.force, progress=not args.quiet, command=command_line()
    )


def _resume_numerics(args: argparse.Namespace) -> None:
    """The resumed run's numerics mode (its config.toml's); a run that cannot be read is left
    to ``train_command``, which says why in its own words."""
    from crestrl.config import load_config

    path = args.resume / "config.toml"
    try:
        config = load_config(path) if path.is_file() and not path.is_symlink() else None
    except CrestrlError:
        return
    if config is not None:
        use_numerics(config.numerics.portable, args, f"train --resume {args.resume}")
