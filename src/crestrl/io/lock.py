"""One writer per run directory: an OS file lock beside the directory it guards.

A process that writes ``runs/x`` holds an exclusive :func:`fcntl.flock` on ``runs/.x.lock``.
The operating system drops the lock when the process exits, however it exits (kill -9
included), so a lock is never stale; a lock file left behind by a killed process is simply
taken over by the next writer. A second process asking for the lock is refused at once with
:class:`RunDirBusyError` instead of waiting.

The lock file is opened with ``O_NOFOLLOW`` and must be a regular file: a symbolic link or a
file that is not a crestrl lock (``pid N: note``) at its place is refused in one line and
left as it is; a crestrl lock left by a killed process is unlinked and made afresh, never
emptied and rewritten.

The lock file lives beside the run directory rather than in it because the staged writers
(``simulate``, ``evaluate``, ``demo``) create the directory only when they finish, and
because a run directory's contents should be the run's results only.

Locks are per process and re-entrant: asking again for a lock this process already holds
succeeds and leaves it held until the first holder releases it.
"""

from __future__ import annotations

import contextlib
import errno
import os
import re
import stat
from collections.abc import Iterator
from pathlib import Path

from crestrl.errors import CrestrlError

try:
    import fcntl
except ImportError:  # pragma: no cover - Windows has no flock; runs there are unguarded
    fcntl = None  # type: ignore[assignment]

__all__ = ["RunDirBusyError", "RunDirLock", "hold_lock", "lock_path", "locked", "release_lock"]

StrPath = str | os.PathLike[str]


class RunDirBusyError(CrestrlError):
    """Another process is writing the run directory."""


# Locks this process holds, by lock-file path; their holders release them.
_HELD: dict[Path, RunDirLock] = {}


def lock_path(out: StrPath) -> Path:
    """The lock file of run directory ``out``: ``.<name>.lock`` in its parent directory.

    The parent is resolved (symbolic links and ``..``) so that two spellings of one directory
    share one lock.
    """
    target = Path(os.path.abspath(out))
    if not target.name:
        raise CrestrlError(f"output directory {out} has no name (a file-system root?)")
    return Path(os.path.realpath(target.parent)) / f".{target.name}.lock"


def _holder(path: Path) -> str:
    try:
        text = path.read_text(encoding="utf-8", errors="replace").strip()
    except OSError:
        return ""
    return f" ({text})" if text else ""


class RunDirLock:
    """The held lock of one run directory; :meth:`release` gives it up."""

    def __init__(self, out: Path, path: Path, fd: int | None) -> None:
        self.out = out
        self.path = path
        self._fd = fd

    @property
    def held(self) -> bool:
        """Whether this process holds the lock now."""
        return self._fd is not None

    def release(self) -> None:
        """Delete the lock file and drop the lock (idempotent)."""
        fd, self._fd = self._fd, None
        if fd is None:
            return
        _HELD.pop(self.path, None)
        # Unlink while still holding the lock: a process that opened the old file meanwhile
        # finds, once it gets the lock, that the path no longer names it and tries again.
        with contextlib.suppress(OSError):
            os.unlink(self.path)
        os.close(fd)


#: What a crestrl lock file holds: ``pid N`` and an optional note (written by :func:`_acquire`).
_LOCK_TEXT = re.compile(rb"(pid [0-9]+(: [^\n]*)?\n?)?")
# Never follow a link; O_NONBLOCK: opening a FIFO planted there does not hang.
_NOFOLLOW = getattr(os, "O_NOFOLLOW", 0) | getattr(os, "O_CLOEXEC", 0) | os.O_NONBLOCK


def _open_lock_file(out: Path, path: Path) -> tuple[int, bool]:
    """The descriptor of the lock file, created if missing, and whether this call created it.

    Opened with ``O_NOFOLLOW``: a symbolic link at ``path`` is refused, never followed, and so
    is anything but a regular file.
    """
    cannot = f"cannot lock output directory {out}"
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        try:
            fd, created = os.open(path, os.O_RDWR | os.O_CREAT | os.O_EXCL | _NOFOLLOW, 0o644), True
        except FileExistsError:
            fd, created = os.open(path, os.O_RDWR | _NOFOLLOW), False
    except OSError as exc:
        if exc.errno == errno.ELOOP or os.path.islink(path):
            raise CrestrlError(
                f"{cannot}: {path} is a symbolic link, not a crestrl lock file; remove it"
            ) from None
        raise CrestrlError(f"{cannot}: cannot create {path} ({exc.strerror})") from None
    if not stat.S_ISREG(os.fstat(fd).st_mode):
        os.close(fd)
        raise CrestrlError(f"{cannot}: {path} is not a regular file, not a crestrl lock file")
    return fd, created


def _acquire(out: Path, path: Path, note: str) -> RunDirLock:
    if fcntl is None:  # pragma: no cover
        return RunDirLock(out, path, None)
    while True:
        try:
            fd, created = _open_lock_file(out, path)
        except FileNotFoundError:  # pragma: no cover - deleted between the two opens
            continue
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            os.close(fd)
            raise RunDirBusyError(
                f"{out} is being written by another crestrl process{_holder(path)}; wait for "
                "it to finish or choose another --out"
            ) from None
        except OSError as exc:  # e.g. a file system without locks
            os.close(fd)
            raise CrestrlError(f"cannot lock {path} ({exc.strerror})") from None
        try:
            same = os.stat(path, follow_symlinks=False).st_ino == os.fstat(fd).st_ino
        except FileNotFoundError:
            same = False
        if not same:  # the previous holder deleted this file after we opened it
            os.close(fd)
            continue
        if not created:
            # Left by a killed crestrl (its lock died with it), or someone else's file. Never
            # emptied: ours is unlinked and made afresh, anything else is refused untouched.
            content = os.pread(fd, 4097, 0)
            if len(content) > 4096 or not _LOCK_TEXT.fullmatch(content):
                os.close(fd)
                raise CrestrlError(
                    f"cannot lock output directory {out}: {path} exists and is not a crestrl "
                    "lock file; move it away or choose another --out"
                )
            with contextlib.suppress(FileNotFoundError):
                os.unlink(path)
            os.close(fd)
            continue
        with contextlib.suppress(OSError):
            os.write(fd, f"pid {os.getpid()}{note}\n".encode())
        return RunDirLock(out, path, fd)


def hold_lock(out: StrPath, note: str = "") -> RunDirLock | None:
    """Take the lock of ``out``; ``None`` if this process holds it already (nothing to release).

    ``note`` (e.g. the command) is written into the lock file and shown to a refused writer.
    Raises :class:`RunDirBusyError` at once if another process holds it.
    """
    path = lock_path(out)
    if path in _HELD:
        return None
    lock = _acquire(Path(out), path, f": {note}" if note else "")
    _HELD[path] = lock
    return lock


def release_lock(out: StrPath) -> None:
    """Give up this process's lock of ``out`` whoever took it (a no-op if none is held)."""
    lock = _HELD.get(lock_path(out))
    if lock is not None:
        lock.release()


@contextlib.contextmanager
def locked(out: StrPath, note: str = "") -> Iterator[None]:
    """Hold the lock of ``out`` for the block (re-entrant: an inner block changes nothing)."""
    lock = hold_lock(out, note)
    try:
        yield
    finally:
        if lock is not None:
            lock.release()
