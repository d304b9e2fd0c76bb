"""Checks several commands share: the output may be written, the command line, the pretrained
set. Light: nothing here imports the experiments."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

__all__ = ["check_out", "command_line", "pretrained_set", "study_numerics", "use_numerics"]


def check_out(out: Path, force: bool, *, hold: bool = False) -> None:
    """Before any work: ``out`` may be replaced (or ``force``), and can be created and written.

    ``hold``: also lock ``out`` until the process exits (for commands that work before they stage).
    """
    from crestrl.io.rundir import check_can_write, check_writable

    check_writable(out)  # first: its message names why out cannot be made, before any lock
    check_can_write(out, force, hold=hold)


def command_line() -> list[str]:
    """The command as typed, for run.json."""
    return ["crestrl", *sys.argv[1:]]


def pretrained_set(args: argparse.Namespace) -> Any:
    """The set of ``--pretrained-dir``, or the shipped one."""
    from crestrl.reproduce.pretrained import PACKAGE_SET, load_set

    path = args.pretrained_dir if args.pretrained_dir is not None else PACKAGE_SET
    return load_set(path)


def use_numerics(portable: bool, args: argparse.Namespace, what: str = "this run") -> None:
    """Run in the numerics mode a config declares (``numerics.portable``): a command started
    from the command line restarts itself in that mode, before any work; called in-process
    (``cli.main(argv)``) it is refused in one line instead."""
    from crestrl import numerics

    want = bool(portable)
    if want == numerics.active():
        return
    if getattr(args, "restartable", False):
        numerics.restart(want)
    numerics.check(want, what)


def study_numerics(
    spec: Any, out: Path, spec_file: str, args: argparse.Namespace, what: str
) -> None:
    """:func:`use_numerics` for a sweep or map: the mode of its base config (``spec``, or for
    ``--resume`` without CONFIG the one of ``out/spec_file``; a DIR that cannot be read is left
    to the study's own checks)."""
    import json
    import tomllib

    text = spec.base_toml if spec is not None else None
    if text is None:
        try:
            text = json.loads((out / spec_file).read_text(encoding="utf-8"))["base_config"]
            if not isinstance(text, str):
                return
        except (OSError, ValueError, KeyError, TypeError):
            return
    try:
        table = tomllib.loads(text).get("numerics", {})
    except tomllib.TOMLDecodeError:
        return
    use_numerics(isinstance(table, dict) and table.get("portable") is True, args, what)
