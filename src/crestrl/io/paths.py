"""Paths that come from files, and paths written inside a directory, checked before use.

Two helpers, one per question:

- :func:`inside`: a name read from a file (a run key of ``report.json`` or ``pretrained.json``,
  a file of a manifest) as a path under ``root``, once it is a plain relative name (the fixed
  :data:`NAME_PATTERN` on every ``/``-separated part) that resolves inside ``root``.
- :func:`write_path`: a path inside ``root`` to write, once no part of it below ``root`` is a
  symbolic link, so a link planted in a run directory is never written through.

:func:`refuse_links` checks a whole directory tree before crestrl writes into it again.
"""

from __future__ import annotations

import os
import re
import stat
from pathlib import Path, PurePosixPath

from crestrl.errors import CrestrlError

__all__ = ["NAME_PATTERN", "UnsafePathError", "inside", "refuse_links", "write_path"]

StrPath = str | os.PathLike[str]

#: One part of a name taken from a file: a letter, digit or ``_`` first (so no ``.``, ``..``,
#: hidden or option-like name), then letters, digits, ``_``, ``.`` and ``-``.
NAME_PATTERN = re.compile(r"[A-Za-z0-9_][A-Za-z0-9_.-]{0,254}")


class UnsafePathError(CrestrlError):
    """A path from a file, or one to write, would leave its directory or follow a link."""


def _within(path: str, root: str) -> bool:
    return path == root or path.startswith(root.rstrip(os.sep) + os.sep)


def inside(root: StrPath, name: object, what: str = "name") -> Path:
    """``root / name`` for a ``name`` read from a file, once it is safe to use.

    ``name`` must be a string of parts matching :data:`NAME_PATTERN` separated by ``/`` (no
    absolute path, no ``..``, no empty part) and must resolve, symbolic links followed, inside
    ``root``. ``what`` says what the name is in the one-line error, e.g. ``"report.json: run
    key"``. Raises :class:`UnsafePathError`.
    """
    parts = name.split("/") if isinstance(name, str) else []
    if not parts or not all(NAME_PATTERN.fullmatch(p) for p in parts):
        raise UnsafePathError(
            f"{what} {name!r} is not a plain relative name (letters, digits, '_', '.' and '-', "
            "parts separated by '/'; no absolute path, no '..')"
        )
    path = Path(root, *parts)
    if not _within(os.path.realpath(path), os.path.realpath(root)):
        raise UnsafePathError(f"{what} {name!r} leads outside {root} through a symbolic link")
    return path


def write_path(root: StrPath, name: StrPath) -> Path:
    """``root / name`` to write, once writing it cannot land outside ``root``.

    ``name`` is relative to ``root`` (or already spelt under it, as ``root / "final" / "x"``);
    no part of it may be ``..`` and no part that exists below ``root``, the last included,
    may be a symbolic link. ``root`` itself may be one: it is what the user named. Raises
    :class:`UnsafePathError` naming the link.
    """
    base, given = Path(root), Path(name)
    outside = UnsafePathError(f"{name} is not a path inside {root}; crestrl writes only there")
    if given.is_absolute() or given.parts[: len(base.parts)] == base.parts:
        try:
            given = given.relative_to(base)
        except ValueError:
            raise outside from None
    rel = PurePosixPath(*given.parts)
    if not rel.parts or ".." in rel.parts:
        raise outside
    path = base
    for part in rel.parts:
        path = path / part
        try:
            mode = os.lstat(path).st_mode
        except FileNotFoundError:
            break  # the rest does not exist yet: the writer creates it
        if stat.S_ISLNK(mode):
            raise UnsafePathError(
                f"{path} is a symbolic link; crestrl does not write through links inside {root} "
                "(replace it with a real file or directory)"
            )
    return base / rel


def refuse_links(root: StrPath, why: str) -> None:
    """Raise :class:`UnsafePathError` if any file or directory below ``root`` is a link.

    For directories crestrl writes into again (``train --resume``, ``reproduce`` into an
    earlier output): ``why`` is the start of the message, e.g. ``"cannot resume runs/x"``.
    """
    for folder, dirs, files in os.walk(root):
        for entry in sorted((*dirs, *files)):
            path = os.path.join(folder, entry)
            if os.path.islink(path):
                raise UnsafePathError(
                    f"{why}: {path} is a symbolic link; crestrl writes only into real files and "
                    "directories there (replace the link with a copy)"
                )
