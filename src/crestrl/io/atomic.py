"""Atomic file writes.

Every file crestrl writes goes through :func:`atomic_path`: the content is written to a hidden
temporary file in the destination directory, flushed to disk, and renamed onto the final name.
A reader therefore sees either the old file or the complete new one, never a truncated file,
even if the writer raises or the process is killed half way.
"""

from __future__ import annotations

import csv
import json
import os
import secrets
from collections.abc import Callable, Iterable, Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import IO, Any

import numpy as np

from crestrl.io.paths import write_path

__all__ = [
    "atomic_path",
    "fsync_dir",
    "save_npz",
    "write_csv",
    "write_json",
    "write_stream",
    "write_text",
]

StrPath = str | os.PathLike[str]


def _fsync_file(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def fsync_dir(directory: Path) -> None:
    """Flush a directory entry (a rename inside it) to disk; a no-op where unsupported.

    Directories cannot be opened on Windows, and some file systems refuse ``fsync`` on them;
    the rename itself is still atomic there, only its durability after a power cut is not
    guaranteed, so failures are ignored.
    """
    try:
        fd = os.open(directory, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


@contextmanager
def atomic_path(path: StrPath, *, inside: StrPath | None = None) -> Iterator[Path]:
    """Yield a temporary path to write to; move it onto ``path`` when the block succeeds.

    The temporary file lives in the same directory as ``path`` (``os.replace`` is only atomic
    within one file system) and is named ``.<name>.<random>.tmp``, so directory listings and
    globs such as ``*.csv`` skip it. It is not created in advance: the block creates it, which
    keeps the permissions the caller's umask gives new files.

    On normal exit the file is fsynced and renamed onto ``path``, replacing any existing file.
    If the block raises, the temporary file is removed, ``path`` is left untouched and the
    exception propagates.

    A symbolic link at ``path`` is replaced, never written through. ``inside``: the directory
    ``path`` must stay in (a run directory); :func:`crestrl.io.paths.write_path` refuses a link
    on any part of ``path`` below it before anything is written.
    """
    final = Path(path) if inside is None else write_path(inside, path)
    tmp = final.with_name(f".{final.name}.{secrets.token_hex(6)}.tmp")
    try:
        yield tmp
        _fsync_file(tmp)
        os.replace(tmp, final)
    except BaseException:
        # BaseException, not Exception: a KeyboardInterrupt must not leave a stray .tmp file.
        tmp.unlink(missing_ok=True)
        raise
    fsync_dir(final.parent)


class _Writes:
    """A binary file whose every write goes through Python, a failure naming ``name``.

    Writers such as ``torch.save`` that are handed a real file write to its descriptor
    themselves and report a full disk as their own ``RuntimeError``; handed this object they
    call :meth:`write`, and the ``OSError`` (with its errno) reaches the caller.
    """

    def __init__(self, fh: IO[bytes], name: Path) -> None:
        self._fh = fh
        self._name = name

    def write(self, data: Any) -> int:
        try:
            return self._fh.write(data)
        except OSError as exc:
            raise OSError(exc.errno, exc.strerror, str(self._name)) from None

    def flush(self) -> None:
        self._fh.flush()


def write_stream(
    path: StrPath, write: Callable[[Any], object], *, inside: StrPath | None = None
) -> None:
    """Write ``path`` atomically by calling ``write(file)`` with a binary file object.

    A failed write raises ``OSError`` naming ``path`` (ENOSPC, EROFS, ...), whatever the
    writing library would have made of it.
    """
    final = Path(path)
    with atomic_path(final, inside=inside) as tmp, open(tmp, "wb") as fh:
        write(_Writes(fh, final))


def write_text(
    path: StrPath, text: str, *, encoding: str = "utf-8", inside: StrPath | None = None
) -> None:
    """Write ``text`` to ``path`` atomically; newlines are written as given (no translation)."""
    with (
        atomic_path(path, inside=inside) as tmp,
        open(tmp, "w", encoding=encoding, newline="") as fh,
    ):
        fh.write(text)


def _json_default(obj: object) -> Any:
    # np.float64 subclasses float and is encoded natively; other NumPy scalars (int64, float32,
    # bool_) and arrays are not, so convert them to the equivalent Python objects. NaN and inf
    # that come out of this are still rejected by allow_nan=False.
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    raise TypeError(f"Object of type {type(obj).__name__} is not JSON serializable")


def write_json(path: StrPath, obj: object, *, inside: StrPath | None = None) -> None:
    """Write ``obj`` as JSON (indent 2, keys in insertion order, trailing newline) atomically.

    NumPy scalars and arrays are converted to Python numbers and lists. NaN and infinity are
    refused with ``ValueError`` because they are not valid JSON and many readers reject them.
    """
    text = json.dumps(obj, indent=2, sort_keys=False, allow_nan=False, default=_json_default)
    write_text(path, text + "\n", inside=inside)


def write_csv(path: StrPath, header: list[str], rows: Iterable[Sequence[Any]]) -> None:
    """Write a CSV file with one header line and one line per row, atomically.

    ``None`` becomes an empty field; floats are written with ``str`` (shortest round-trip
    representation). Lines end with ``\\n``. Raises ``ValueError`` if a row's length differs
    from the header's, before the destination is touched.
    """
    with atomic_path(path) as tmp, open(tmp, "w", encoding="utf-8", newline="") as fh:
        writer = csv.writer(fh, lineterminator="\n")
        writer.writerow(header)
        for i, row in enumerate(rows):
            if len(row) != len(header):
                raise ValueError(f"CSV row {i} has {len(row)} fields, the header has {len(header)}")
            # csv.writer already writes None as an empty field.
            writer.writerow(row)


def save_npz(path: StrPath, /, **arrays: Any) -> None:
    """Save ``arrays`` to a compressed ``.npz`` file at exactly ``path``, atomically.

    ``path`` is positional-only so that an array may itself be called ``path``.
    """
    with atomic_path(path) as tmp, open(tmp, "wb") as fh:
        # Pass a file object: given a file name without ".npz", NumPy would append the suffix
        # and write to a different file than the one atomic_path renames.
        np.savez_compressed(fh, **arrays)
