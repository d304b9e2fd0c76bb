"""Run directories that appear complete or not at all.

A run writes all its outputs into a hidden staging directory beside the requested output
directory and only renames it into place when everything succeeded. A crashed or interrupted
run therefore never leaves a half-written run directory, and never damages the results of an
earlier run at the same path.

A process writing a run directory holds its lock (:mod:`crestrl.io.lock`) from before the
work starts until the directory is in place, so a second writer is refused at once.

``--force`` replaces only what crestrl wrote (:func:`check_replaceable`): a directory holding
the marker file :data:`MARKER`, which every staged run directory gets, or one of the records
crestrl wrote at the top of its outputs before the marker existed (:data:`RECORDS`); an empty
directory; never the current directory, one of its parents or the home directory.
"""

from __future__ import annotations

import atexit
import json
import os
import secrets
import shutil
import tempfile
import warnings
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from crestrl.errors import CrestrlError, OutputExistsError
from crestrl.io.atomic import fsync_dir
from crestrl.io.lock import hold_lock, locked, release_lock
from crestrl.io.paths import write_path

__all__ = [
    "MARKER",
    "RECORDS",
    "check_can_write",
    "check_replaceable",
    "check_writable",
    "claim_run_dir",
    "is_crestrl_output",
    "mark_output",
    "remove_output",
    "staged_run_dir",
]

StrPath = str | os.PathLike[str]

# Never follow a link; O_NONBLOCK: opening a FIFO planted there does not hang.
_NOFOLLOW = getattr(os, "O_NOFOLLOW", 0) | getattr(os, "O_CLOEXEC", 0) | os.O_NONBLOCK

#: The marker file of a directory crestrl made; ``--force`` replaces only such directories.
MARKER = ".crestrl"
_MARKER_TEXT = "written by crestrl: `--force` may replace this directory\n"
#: Records at the top of the outputs crestrl wrote before :data:`MARKER` existed (runs,
#: sweeps, reproduce reports, pretrained sets, benchmarks, evaluations), each with a key its
#: JSON object always holds; such a directory counts as crestrl's too.
RECORDS = {
    "run.json": "environment",
    "sweep.json": "base_config",
    "report.json": "claims",
    "pretrained.json": "kind",
    "bench.json": "level",
    "summary.json": "actor",
}


def mark_output(directory: StrPath) -> None:
    """Write :data:`MARKER` into ``directory``: crestrl made it, ``--force`` may replace it.

    Made in place, not through an atomic write's hidden temporary: the marker is the first
    file of a new run directory, and a kill between that temporary's creation and its rename
    left a directory holding ``..crestrl.<hex>.tmp`` alone, which ``--force`` then refused as
    not crestrl's. The marker's presence is the mark (its text is never read), so a kill at
    any moment leaves the directory empty or marked.
    """
    path = write_path(directory, MARKER)  # never written through a link planted there
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC | _NOFOLLOW, 0o666)
    try:
        os.write(fd, _MARKER_TEXT.encode())
        os.fsync(fd)
    finally:
        os.close(fd)
    fsync_dir(Path(directory))


def _is_record(path: Path, key: str) -> bool:
    if path.is_symlink() or not path.is_file() or path.stat().st_size > 64 << 20:
        return False
    try:
        data = json.loads(path.read_bytes())
    except (OSError, ValueError):
        return False
    return isinstance(data, dict) and key in data


def is_crestrl_output(directory: StrPath) -> bool:
    """Whether ``directory`` holds :data:`MARKER` or one of the :data:`RECORDS` (a real file)."""
    d = Path(directory)
    marker = d / MARKER
    if marker.is_file() and not marker.is_symlink():
        return True
    return any(_is_record(d / name, key) for name, key in RECORDS.items())


def _protected(out: Path) -> str | None:
    """Why ``out`` may never be replaced (the current directory, a parent, home), or None."""
    real = Path(os.path.realpath(out))
    try:
        cwd = Path(os.path.realpath(os.getcwd()))
    except OSError:  # the current directory was deleted: nothing of it to protect
        cwd = None
    if cwd is not None and real == cwd:
        return "is the current directory"
    if cwd is not None and real in cwd.parents:
        return "contains the current directory"
    if real == Path(os.path.realpath(Path.home())):
        return "is the home directory"
    return None


def check_replaceable(out: StrPath) -> None:
    """Raise :class:`~crestrl.errors.OutputExistsError` unless ``--force`` may replace ``out``.

    Allowed: nothing there, an empty directory, or a directory crestrl wrote
    (:func:`is_crestrl_output`). Refused, in one line: the current directory, one of its
    parents or the home directory (always), a file, a symbolic link, any other directory.
    """
    path = Path(out)
    if not os.path.lexists(path):
        return
    why = _protected(path)
    if why is not None:
        raise OutputExistsError(
            f"output directory {out} {why}; crestrl never replaces it, its parents or the home "
            "directory: choose another --out"
        )
    if path.is_symlink():
        raise OutputExistsError(
            f"output path {out} is a symbolic link; --force replaces only directories crestrl "
            "wrote: choose another --out"
        )
    if not path.is_dir():
        raise OutputExistsError(
            f"output path {out} is a file, not a directory crestrl wrote; --force does not "
            "replace it: choose another --out"
        )
    if _refusal(path) is not None and not is_crestrl_output(path):
        raise OutputExistsError(
            f"output directory {out} was not written by crestrl (no {MARKER} or crestrl record "
            f"such as run.json in it); --force replaces only crestrl's outputs: choose another "
            "--out or remove it yourself"
        )


def remove_output(out: StrPath) -> None:
    """Delete ``out`` for ``--force``, once :func:`check_replaceable` allows it.

    What makes ``out`` crestrl's (:data:`MARKER`, a record) is deleted last, so that a kill
    half way leaves a directory the next ``--force`` still replaces.
    """
    check_replaceable(out)
    path = Path(out)
    if not path.is_dir():
        return
    with os.scandir(path) as listing:
        entries = sorted(listing, key=lambda e: e.name == MARKER or e.name in RECORDS)
    for entry in entries:
        if entry.is_dir(follow_symlinks=False):
            shutil.rmtree(entry.path)
        else:
            os.unlink(entry.path)
    os.rmdir(path)


def _refusal(out: Path) -> str | None:
    """Why ``out`` may not be written without force, or ``None`` if it may."""
    # lexists, not exists: a dangling symlink is still something we would overwrite.
    if not os.path.lexists(out):
        return None
    if out.is_dir():
        with os.scandir(out) as entries:
            if next(entries, None) is None:
                return None  # an empty directory holds nothing to lose
        return f"output directory {out} already exists and is not empty"
    return f"output path {out} already exists and is not a directory"


def check_can_write(out: StrPath, force: bool = False, *, hold: bool = False) -> None:
    """Raise :class:`~crestrl.errors.OutputExistsError` if a run may not write to ``out``.

    ``out`` may be written if it does not exist, is an empty directory, or ``force`` is true
    and :func:`check_replaceable` allows it; never the current directory, one of its parents
    or the home directory. Nothing is created or changed on disk, so a CLI can call this
    before starting long work.

    ``hold``: first take the lock of ``out`` (creating its lock file beside it) and keep it
    until :func:`staged_run_dir` of ``out`` finishes or the process exits; raises
    :class:`~crestrl.io.lock.RunDirBusyError` if another process is writing ``out``.
    """
    if hold:
        lock = hold_lock(out)
        if lock is not None:
            atexit.register(lock.release)  # deletes the lock file unless released before
    if force or (os.path.lexists(out) and _protected(Path(out)) is not None):
        check_replaceable(out)
    if force:
        return
    reason = _refusal(Path(out))
    if reason is not None:
        _refuse_if_busy(out)
        raise OutputExistsError(f"{reason}; pass --force to overwrite it or choose another --out")


def _refuse_if_busy(out: StrPath) -> None:
    """Raise :class:`~crestrl.io.lock.RunDirBusyError` if another process holds the lock of
    ``out``: a run still being written is named as such rather than as a full directory."""
    from crestrl.io.lock import RunDirBusyError

    try:
        with locked(out):
            pass
    except RunDirBusyError:
        raise
    except CrestrlError:
        pass  # no lock can be taken here (e.g. a read-only parent): the refusal says enough


def check_writable(out: StrPath) -> None:
    """Raise :class:`~crestrl.errors.CrestrlError` in one line if ``out`` could not be created
    and written: a parent that is a file, a read-only file system, no permission.

    Tries what a run will do, creating and deleting a small file in the folder that will hold
    ``out`` (the nearest existing one), so a CLI learns this before starting long work.
    """
    target = Path(os.path.abspath(out))
    folder = target.parent
    while not os.path.lexists(folder):
        folder = folder.parent
    if not folder.is_dir():
        raise CrestrlError(f"cannot create output {out}: {folder} is not a directory")
    try:
        fd, probe = tempfile.mkstemp(prefix=f".{target.name}.probe-", dir=folder)
        try:
            os.write(fd, b"crestrl")
        finally:
            os.close(fd)
            os.unlink(probe)
    except OSError as exc:
        raise CrestrlError(f"cannot write output {out}: {folder}: {exc.strerror or exc}") from None


def _new_sibling_dir(target: Path, tag: str) -> Path:
    """Create a hidden, uniquely named directory beside ``target`` and return its path."""
    while True:
        candidate = target.with_name(f".{target.name}.{tag}-{secrets.token_hex(4)}")
        try:
            # os.mkdir rather than tempfile.mkdtemp: mkdtemp creates mode 0o700, and this
            # directory becomes the user's run directory, which should get the usual umask mode.
            os.mkdir(candidate)
        except FileExistsError:
            continue
        return candidate


def _free_sibling_name(target: Path, tag: str) -> Path:
    while True:
        candidate = target.with_name(f".{target.name}.{tag}-{secrets.token_hex(4)}")
        if not os.path.lexists(candidate):
            return candidate


def _remove(path: Path) -> None:
    """Delete a file, symlink or directory tree; warn instead of failing if that is impossible."""
    try:
        if path.is_dir() and not path.is_symlink():
            shutil.rmtree(path)
        else:
            path.unlink()
    except OSError as exc:
        # The new results are already in place; failing now would report a successful run as
        # failed, so only tell the user where the leftover is.
        warnings.warn(f"could not delete the previous output at {path}: {exc}", stacklevel=3)


def _commit(staging: Path, target: Path, force: bool) -> None:
    """Move ``staging`` onto ``target``, replacing an existing ``target`` (checked by caller)."""
    if os.path.lexists(target):
        # Something may have appeared at target while the run was working (or, with force,
        # changed into something crestrl may not replace). Keep the results in the staging
        # directory rather than deleting hours of work.
        try:
            if force or _protected(target) is not None:
                check_replaceable(target)
            elif (reason := _refusal(target)) is not None:
                raise OutputExistsError(f"{reason} (it appeared during the run)")
        except OutputExistsError as exc:
            raise OutputExistsError(f"{exc}; the results were kept in {staging}") from None
        # Two renames: POSIX cannot rename a directory onto a non-empty one, and Windows onto
        # any existing one. Between them target briefly does not exist, but it is never partial.
        backup = _free_sibling_name(target, "old")
        os.rename(target, backup)
        try:
            os.rename(staging, target)
        except BaseException:
            os.rename(backup, target)
            raise
        fsync_dir(target.parent)
        _remove(backup)
    else:
        os.rename(staging, target)
        fsync_dir(target.parent)


@contextmanager
def claim_run_dir(out: StrPath, *, force: bool = False, check: bool = True) -> Iterator[None]:
    """Hold the lock of ``out`` for the block, then (``check``) re-run :func:`check_can_write`.

    The check runs under the lock, so a writer that finished between a caller's own early
    check and this claim is not overwritten without ``force``. Re-entrant within a process.
    """
    with locked(out):
        if check:
            check_can_write(out, force)
        yield


@contextmanager
def staged_run_dir(out: StrPath, *, force: bool = False) -> Iterator[Path]:
    """Yield a fresh, empty staging directory that becomes ``out`` when the block succeeds.

    First checks, before creating anything, that ``out`` may be written (see
    :func:`check_can_write`); raises :class:`~crestrl.errors.OutputExistsError` if not. Then
    creates the parent directories of ``out`` if needed and a hidden staging directory
    ``.<name>.staging-<random>`` in the same parent (so the final rename stays on one file
    system and is atomic).

    - If the block raises (including ``KeyboardInterrupt``), the staging directory is deleted
      and ``out`` is left exactly as it was.
    - If the block succeeds and ``out`` does not exist, the staging directory is renamed to
      ``out``. If ``out`` exists (an empty directory, or anything with ``force``), it is renamed
      to a hidden backup, the staging directory is renamed to ``out`` and the backup is deleted.
    - If moving into place fails, the staging directory is kept and the error propagates.

    The lock of ``out`` is held throughout and released at the end, also a lock taken earlier
    with ``check_can_write(out, hold=True)``.
    """
    given = Path(out)
    try:
        with claim_run_dir(given, force=force):
            yield from _staged(given, force)
    finally:
        release_lock(given)


def _staged(given: Path, force: bool) -> Iterator[Path]:
    # Work on an absolute path so that "." or "runs/x/.." still have a name and a parent.
    target = Path(os.path.abspath(given))
    if not target.name:
        raise ValueError(f"output directory {given} has no name (a file-system root?)")
    target.parent.mkdir(parents=True, exist_ok=True)
    staging = _new_sibling_dir(target, "staging")
    try:
        yield staging
        mark_output(staging)  # written last: the block may want its directory empty
    except BaseException:
        shutil.rmtree(staging, ignore_errors=True)
        raise
    _commit(staging, target, force)
