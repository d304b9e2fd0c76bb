"""The ``crestrl`` command line. It only parses arguments and calls the experiments.

Every user error is reported as one line on stderr with exit code 2 and no traceback, and is
detected before anything is written.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any, NoReturn

from crestrl import __version__
from crestrl.errors import CrestrlError

EXIT_USAGE = 2


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> NoReturn:
        # One line, as for every other user error (argparse prints usage too by default).
        self.exit(EXIT_USAGE, f"{self.prog}: error: {message} (see --help)\n")


def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"{value} must be at least 1")
    return value


def _nonneg_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"{value} must be 0 or more")
    return value


def _add_config_args(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "config",
        metavar="CONFIG",
        help="a scenario TOML file or a bundled scenario name (see `crestrl scenarios`)",
    )
    p.add_argument(
        "--set",
        dest="overrides",
        action="append",
        default=[],
        metavar="SECTION.KEY=VALUE",
        help="override one config value (TOML syntax, bare words allowed); repeatable, "
        "e.g. --set c3a.enabled=true --set leaders.count=5",
    )


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="crestrl",
        description="Collective neural crest cell migration: particle dynamics, diffusing "
        "chemicals and reinforcement learning (Zhang, Chai, Sun & Lykotrafitis).",
    )
    parser.add_argument("--version", action="version", version=f"crestrl {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)

    sim = sub.add_parser(
        "simulate",
        help="run a rule-based policy for many episodes and write arrivals and trajectories",
        description="Run the agent-based model (or a random policy) on a scenario. Writes "
        "OUT/config.toml (resolved, with the seed), OUT/run.json, OUT/summary.json, "
        "OUT/arrivals.csv and, for the first K episodes, OUT/trajectories/episode_XXXX.npz "
        "and .extxyz (OVITO/ASE).",
    )
    _add_config_args(sim)
    sim.add_argument(
        "--policy",
        choices=("gradient", "random"),
        default="gradient",
        help="gradient: the agent-based model (paper's theoretical solution); random: uniform "
        "random directions (default: gradient)",
    )
    sim.add_argument(
        "--episodes", type=_positive_int, default=100, help="number of episodes (default 100)"
    )
    sim.add_argument(
        "--seed", type=_nonneg_int, default=None, help="root seed (default: the config's seed)"
    )
    sim.add_argument("--out", type=Path, required=True, help="output directory (must not exist)")
    sim.add_argument(
        "--save-trajectories",
        type=_nonneg_int,
        default=0,
        metavar="K",
        help="save full trajectories of the first K episodes (default 0)",
    )
    sim.add_argument(
        "--force", action="store_true", help="replace OUT if it exists (only once the run is done)"
    )
    sim.add_argument("--quiet", action="store_true", help="no progress bar")

    demo = sub.add_parser(
        "demo",
        help="the main job of `make demo`: a baseline simulation with a figure",
        description="Simulate the agent-based model on single_leader and leaders_coa and draw "
        "a figure of trajectories and arrival steps into OUT.",
    )
    demo.add_argument("--out", type=Path, default=Path("runs/demo"), help="output directory")
    demo.add_argument("--episodes", type=_positive_int, default=200, help="episodes (default 200)")
    demo.add_argument("--seed", type=_nonneg_int, default=0, help="root seed (default 0)")
    demo.add_argument("--force", action="store_true", help="replace OUT if it exists")

    scen = sub.add_parser("scenarios", help="list the bundled scenarios")
    scen.add_argument("--show", metavar="NAME", help="print one scenario's resolved config")
    return parser


def _cmd_simulate(args: argparse.Namespace) -> int:
    from crestrl.config import load_config
    from crestrl.experiments.runs import write_simulation
    from crestrl.io.rundir import check_can_write

    overrides = list(args.overrides)
    if args.seed is not None:
        overrides.append(f"seed={args.seed}")
    config = load_config(args.config, overrides)
    if args.save_trajectories > args.episodes:
        raise CrestrlError(
            f"--save-trajectories {args.save_trajectories} exceeds --episodes {args.episodes}"
        )
    check_can_write(args.out, args.force)
    summary = write_simulation(
        config,
        policy=args.policy,
        episodes=args.episodes,
        out=args.out,
        save_trajectories=args.save_trajectories,
        force=args.force,
        progress=not args.quiet,
        command=_command_line(),
    )
    mean = summary["mean_arrival_steps"]
    mean_text = f"{mean:.2f}" if isinstance(mean, float) else "n/a"
    print(
        f"{summary['episodes']} episodes of {config.scenario.name} ({args.policy}): mean arrival "
        f"{mean_text} steps, arrived fraction {summary['arrived_fraction']:.3f} -> {args.out}"
    )
    return 0


def _cmd_demo(args: argparse.Namespace) -> int:
    from crestrl.experiments.demo import run_demo
    from crestrl.io.rundir import check_can_write

    check_can_write(args.out, args.force)
    run_demo(args.out, episodes=args.episodes, seed=args.seed, force=args.force)
    return 0


def _cmd_scenarios(args: argparse.Namespace) -> int:
    from crestrl.config import bundled_scenarios, load_config

    if args.show:
        print(load_config(args.show).to_toml(), end="")
        return 0
    for name in bundled_scenarios():
        cfg = load_config(name)
        print(f"{name:20s} {cfg.scenario.description}")
    return 0


def _command_line() -> list[str]:
    return ["crestrl", *sys.argv[1:]]


COMMANDS: dict[str, Any] = {
    "simulate": _cmd_simulate,
    "demo": _cmd_demo,
    "scenarios": _cmd_scenarios,
}


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(COMMANDS[args.command](args))
    except CrestrlError as exc:
        print(f"crestrl: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        print("crestrl: interrupted; nothing was moved into the output directory", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
