"""The ``crestrl`` command line: the options several commands share, the table of commands
(each a module of :mod:`crestrl.commands`) and the mapping from errors to exit codes.

Every user error is reported as one line on stderr with exit code 2 and no traceback, and is
detected before anything is written.
"""

from __future__ import annotations

import argparse
import errno
import importlib
import os
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any, NoReturn

from crestrl import __version__
from crestrl.errors import CrestrlError, escaped, shown

EXIT_USAGE = 2

#: Write errors the user can fix (disk full, read-only file system, permissions): one line.
_WRITE_ERRNOS = frozenset(
    {errno.ENOSPC, errno.EROFS, errno.EACCES, errno.EPERM, errno.EDQUOT, errno.EFBIG}
)


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> NoReturn:
        # One line, as for every other user error (argparse prints usage too by default);
        # escaped, since argparse echoes unrecognized arguments as they were typed.
        self.exit(EXIT_USAGE, f"{self.prog}: error: {escaped(message)} (see --help)\n")


# Limits before work: every integer option has a maximum, checked while parsing, so that no
# number given on the command line sizes memory or time without bound (docs/guide/cli.md).
#: Most episodes of one simulation or evaluation (and the C3a/frame intervals, in frames).
MAX_EPISODES = 1_000_000
#: Largest seed: TOML integers are signed 64-bit, and the seed goes into config.toml.
MAX_SEED = 2**63 - 1
#: Most processes, Ray actors or training seeds one command starts.
MAX_JOBS = 1024
MAX_TRAIN_SEEDS = 100
#: Most seeds per sweep combination (the sweep's runs are limited too: sweep.MAX_SWEEP_RUNS).
MAX_SWEEP_SEEDS = 1000
#: Most env steps of the demo's training.
MAX_TRAIN_STEPS = 10**12
#: Video: playback rate, frame stride, panels per row (the pixels: video.MAX_PIXELS).
MAX_FPS, MAX_STRIDE, MAX_COLUMNS = 1000, 10_000_000, 100


def int_in(low: int, high: int) -> Any:
    """An argparse type: an integer in ``low..high``, refused with a one-line message
    otherwise; its ``low`` and ``high`` are kept on it (for --help and the tests)."""

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{shown(text)} is not an integer") from None
        if value < low:
            raise argparse.ArgumentTypeError(
                f"{value} must be at least 1" if low == 1 else f"{value} must be {low} or more"
            )
        if value > high:
            raise argparse.ArgumentTypeError(f"{value} must be at most {high}")
        return value

    parse.low, parse.high = low, high  # type: ignore[attr-defined]
    parse.__doc__ = f"An argparse type: an integer in {low}..{high}."
    return parse


seed_type = int_in(0, MAX_SEED)
episodes_type = int_in(1, MAX_EPISODES)
jobs_type = int_in(1, MAX_JOBS)


def episode_arg(text: str) -> int | str:
    """An argparse type: 'all' or an episode index >= 0."""
    return "all" if text == "all" else episode_index_type(text)


episode_index_type = int_in(0, MAX_EPISODES)
episode_arg.low, episode_arg.high = 0, MAX_EPISODES  # type: ignore[attr-defined]


def add_set_arg(p: argparse.ArgumentParser, example: str) -> None:
    """Add the repeatable ``--set SECTION.KEY=VALUE`` to ``p``, its help showing ``example``."""
    p.add_argument(
        "--set",
        dest="overrides",
        action="append",
        default=[],
        metavar="SECTION.KEY=VALUE",
        help=f"override one config value (TOML syntax, bare words allowed); repeatable, e.g. "
        f"{example}",
    )


def add_config_args(p: argparse.ArgumentParser) -> None:
    """Add the positional ``CONFIG`` (a TOML file or bundled scenario) and ``--set`` to ``p``."""
    p.add_argument(
        "config",
        metavar="CONFIG",
        help="a scenario TOML file or a bundled scenario name (see `crestrl scenarios`)",
    )
    add_set_arg(p, "--set c3a.enabled=true --set leaders.count=5")


#: The help of a ``--seed`` whose default is the config's own seed.
CONFIG_SEED_HELP = "root seed (default: the config's seed)"


def add_ray_args(p: argparse.ArgumentParser, *, listen: bool) -> None:
    """Add ``--address`` to ``p`` and, when ``listen``, ``--listen`` with its confirmation."""
    p.add_argument(
        "--address",
        default=None,
        metavar="HOST:PORT",
        help="run on the Ray cluster started with `ray start --head` there (default: an "
        "embedded Ray on this machine, listening on 127.0.0.1 only). What that cluster "
        "exposes is set by its `ray start`, not by crestrl: Ray binds every interface of its "
        "nodes, and whoever reaches them with the cluster's token (RAY_AUTH_MODE=token, Ray's "
        "default, sent unencrypted; none if the cluster disabled it) runs code there; see "
        "docs/distributed.md",
    )
    if listen:
        p.add_argument(
            "--listen",
            default=None,
            metavar="ADDR",
            help="start the embedded Ray with node address ADDR, an IP address of this machine, "
            "so other machines can join it with `ray start --address ADDR:PORT`. Ray then binds "
            "its servers (GCS, raylet, object manager, workers) on every interface of this "
            "machine, not on ADDR alone; they check only Ray's token (unencrypted), and whoever "
            "reaches them with it runs code as you. Refused without "
            "--listen-all-interfaces-i-understand, except for ADDR 127.0.0.1 (Ray keeps that "
            "on the loopback)",
        )
        p.add_argument(
            "--listen-all-interfaces-i-understand",
            dest="listen_all_interfaces",
            action="store_true",
            help="confirm --listen ADDR, knowing that Ray binds every interface, not ADDR",
        )


def shared_options(
    *,
    force: str,
    quiet: str | None = "no progress bar",
    seed: tuple[int | None, str] | None = None,
) -> argparse.ArgumentParser:
    """A parent parser with the options most commands share: ``--force`` (with what it
    replaces), ``--quiet`` unless None, and ``--seed`` as ``(default, help)`` when given."""
    p = _Parser(add_help=False)
    if seed is not None:
        p.add_argument("--seed", type=seed_type, default=seed[0], help=seed[1])
    p.add_argument("--force", action="store_true", help=force)
    if quiet is not None:
        p.add_argument("--quiet", action="store_true", help=quiet)
    return p


def add_pretrained_args(p: argparse.ArgumentParser, metavar: str | None, text: str) -> None:
    """Add ``--pretrained`` (a flag when ``metavar`` is None, else a value) and
    ``--pretrained-dir`` to ``p``."""
    if metavar is None:
        p.add_argument("--pretrained", action="store_true", help=text)
    else:
        p.add_argument("--pretrained", metavar=metavar, default=None, help=text)
    p.add_argument(
        "--pretrained-dir",
        type=Path,
        default=None,
        metavar="SET",
        help="a pretrained set made by `crestrl export-pretrained` instead of the shipped one",
    )


#: Every command, in the order of --help, with its module in crestrl.commands: each module owns
#: its options (``add_parser(sub)``), its checks and its body (``run(args)``).
COMMANDS: dict[str, str] = {
    "simulate": "simulate",
    "train": "train",
    "evaluate": "evaluate",
    "sweep": "sweep",
    "map": "map",
    "demo": "demo",
    "render": "render",
    "view": "view",
    "reproduce": "reproduce",
    "export-pretrained": "export_pretrained",
    "bench": "bench",
    "scenarios": "scenarios",
}


def _command(name: str) -> Any:
    return importlib.import_module(f"crestrl.commands.{COMMANDS[name]}")


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of every ``crestrl`` subcommand."""
    parser = _Parser(
        prog="crestrl",
        description="Collective neural crest cell migration: particle dynamics, diffusing "
        "chemicals and reinforcement learning (Zhang, Chai, Sun & Lykotrafitis).",
    )
    parser.add_argument("--version", action="version", version=f"crestrl {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    for name in COMMANDS:
        _command(name).add_parser(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``crestrl`` with ``argv``; returns the exit code (2 with one line on stderr for a user
    error).
    """
    parser = build_parser()
    args = parser.parse_args(argv)
    # Only the command line's own process may restart itself (crestrl.numerics.restart).
    args.restartable = argv is None
    try:
        return int(_command(args.command).run(args))
    except CrestrlError as exc:
        # Escaped: a message may quote a path or value the user gave, and stays one line.
        print(f"crestrl: error: {escaped(str(exc))}", file=sys.stderr)
        return EXIT_USAGE
    except OSError as exc:
        if exc.errno not in _WRITE_ERRNOS:
            raise
        # Staged outputs are removed on the way out, so the previous output is still intact.
        # A failed write() names no file; the command's output is then the one to name.
        where = exc.filename if exc.filename is not None else getattr(args, "out", None)
        where = where if where is not None else "the output"
        print(
            f"crestrl: error: {escaped(f'cannot write {where}: {exc.strerror or exc}')}",
            file=sys.stderr,
        )
        return EXIT_USAGE
    except KeyboardInterrupt:
        print("crestrl: interrupted; nothing was moved into the output directory", file=sys.stderr)
        return 130
    except BrokenPipeError:  # e.g. `crestrl scenarios | head`: the reader left early
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
