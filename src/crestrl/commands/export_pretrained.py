"""``crestrl export-pretrained``: a reproduce output's actors as a pretrained set."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from crestrl.cli import shared_options
from crestrl.commands.common import check_out

__all__ = ["add_parser", "run"]


def add_parser(sub: Any) -> None:
    """Add ``export-pretrained`` to the subparsers ``sub``."""
    exp = sub.add_parser(
        "export-pretrained",
        parents=[shared_options(force="replace an existing set in OUT", quiet=None)],
        help="export the trained actors of a reproduce output as a pretrained set",
        description="Write the actors of every training run of DIR (the output of `crestrl "
        "reproduce`: every stage, training seed and budget-study run its report.json names) "
        "as small .npz files with their resolved configs, training budgets and sha256 "
        "manifests, into OUT (default: the set shipped with the package, "
        "crestrl/pretrained/agents). `crestrl evaluate --pretrained STAGE` and `crestrl "
        "reproduce --pretrained` evaluate them without training.",
    )
    exp.add_argument("dir", metavar="DIR", type=Path, help="output directory of crestrl reproduce")
    exp.add_argument("--out", type=Path, default=None, help="the set to write")


def run(args: argparse.Namespace) -> int:
    """``crestrl export-pretrained``: check ``args`` (one line, exit 2, before work), then run."""
    from crestrl.reproduce.pretrained import PACKAGE_SET, export_set

    out = args.out if args.out is not None else PACKAGE_SET
    check_out(out, args.force)
    pset = export_set(args.dir, out, force=args.force)
    print(
        f"exported {len(set(pset.runs.values()))} runs ({len(pset.train_seeds)} training "
        f"seed(s), budget {pset.budget}) to {out}"
    )
    return 0
