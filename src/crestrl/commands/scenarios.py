"""``crestrl scenarios``: the bundled scenarios."""

from __future__ import annotations

import argparse
from typing import Any

__all__ = ["add_parser", "run"]


def add_parser(sub: Any) -> None:
    """Add ``scenarios`` to the subparsers ``sub``."""
    scen = sub.add_parser("scenarios", help="list the bundled scenarios")
    scen.add_argument("--show", metavar="NAME", help="print one scenario's resolved config")


def run(args: argparse.Namespace) -> int:
    """``crestrl scenarios``: check ``args`` (one line, exit 2, before any work), then run."""
    from crestrl.config import bundled_scenarios, load_config

    if args.show:
        print(load_config(args.show).to_toml(), end="")
        return 0
    names = bundled_scenarios()
    width = max(len(n) for n in names)
    for name in names:
        cfg = load_config(name)
        print(f"{name:{width}s}  {cfg.scenario.description}")
    return 0
