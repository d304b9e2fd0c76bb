"""Staged run directories: refuse before touching anything, replace atomically, clean up."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from crestrl.errors import CrestrlError, OutputExistsError
from crestrl.io import check_can_write, staged_run_dir
from crestrl.io.rundir import MARKER, remove_output


def _snapshot(root: Path) -> dict[str, bytes | None]:
    """Every entry under ``root``: file path -> content, directory path -> None."""
    return {
        str(p.relative_to(root)): (p.read_bytes() if p.is_file() else None)
        for p in sorted(root.rglob("*"))
    }


def _make_old_run(out: Path) -> None:
    """An earlier run's directory, marked as crestrl's (so --force may replace it)."""
    (out / "sub").mkdir(parents=True)
    (out / MARKER).write_text("crestrl\n")
    (out / "metrics.json").write_text('{"old": true}\n')
    (out / "sub" / "traj.npz").write_bytes(b"\x00\x01old")


def test_check_can_write(tmp_path: Path) -> None:
    check_can_write(tmp_path / "missing")
    (tmp_path / "empty").mkdir()
    check_can_write(tmp_path / "empty")
    _make_old_run(tmp_path / "full")
    with pytest.raises(OutputExistsError) as info:
        check_can_write(tmp_path / "full")
    message = str(info.value)
    assert "\n" not in message
    assert str(tmp_path / "full") in message
    assert "--force" in message
    assert "--out" in message
    assert isinstance(info.value, CrestrlError)
    assert isinstance(info.value, FileExistsError)
    check_can_write(tmp_path / "full", force=True)
    (tmp_path / "file").write_text("x")
    with pytest.raises(OutputExistsError, match="not a directory"):
        check_can_write(tmp_path / "file", False)


def test_refuses_non_empty_dir_without_touching_anything(tmp_path: Path) -> None:
    out = tmp_path / "run"
    _make_old_run(out)
    before = _snapshot(tmp_path)
    entered = False
    with pytest.raises(OutputExistsError, match="--force"), staged_run_dir(out):
        entered = True
    assert not entered
    assert _snapshot(tmp_path) == before  # no staging directory was created either


def test_refuses_existing_file(tmp_path: Path) -> None:
    out = tmp_path / "run"
    out.write_text("not a dir")
    with pytest.raises(OutputExistsError), staged_run_dir(out):
        pass
    assert out.read_text() == "not a dir"
    assert [p.name for p in tmp_path.iterdir()] == ["run"]


def test_new_dir_appears_only_on_success(tmp_path: Path) -> None:
    out = tmp_path / "runs" / "a" / "run"  # parents are created
    with staged_run_dir(out) as stage:
        assert stage.parent == out.parent
        assert stage.name.startswith(".")
        assert list(stage.iterdir()) == []
        assert not out.exists()
        (stage / "result.txt").write_text("new")
    assert (out / "result.txt").read_text() == "new"
    assert [p.name for p in out.parent.iterdir()] == ["run"]


def test_force_replaces_old_dir(tmp_path: Path) -> None:
    out = tmp_path / "run"
    _make_old_run(out)
    with staged_run_dir(out, force=True) as stage:
        # The old results stay in place while the run is working.
        assert (out / "metrics.json").exists()
        (stage / "result.txt").write_text("new")
    assert _snapshot(out) == {MARKER: _snapshot(out)[MARKER], "result.txt": b"new"}
    assert [p.name for p in tmp_path.iterdir()] == ["run"]  # backup deleted


def test_force_does_not_replace_a_file(tmp_path: Path) -> None:
    out = tmp_path / "run"
    out.write_text("old file")
    with pytest.raises(OutputExistsError, match="is a file"), staged_run_dir(str(out), force=True):
        pass
    assert out.read_text() == "old file"
    assert [p.name for p in tmp_path.iterdir()] == ["run"]


def test_empty_dir_is_replaced_without_force(tmp_path: Path) -> None:
    out = tmp_path / "run"
    out.mkdir()
    with staged_run_dir(out) as stage:
        (stage / "result.txt").write_text("new")
    assert sorted(_snapshot(out)) == [MARKER, "result.txt"]
    assert [p.name for p in tmp_path.iterdir()] == ["run"]


@pytest.mark.parametrize("exc", [RuntimeError, KeyboardInterrupt])
def test_exception_keeps_old_dir_and_removes_staging(
    tmp_path: Path, exc: type[BaseException]
) -> None:
    out = tmp_path / "run"
    _make_old_run(out)
    before = _snapshot(tmp_path)
    with pytest.raises(exc), staged_run_dir(out, force=True) as stage:
        (stage / "partial.txt").write_text("half")
        (stage / "deep").mkdir()
        raise exc()
    assert _snapshot(tmp_path) == before


def test_exception_without_old_dir_leaves_nothing(tmp_path: Path) -> None:
    out = tmp_path / "run"
    with pytest.raises(ValueError), staged_run_dir(out) as stage:
        (stage / "partial.txt").write_text("half")
        raise ValueError("diverged")
    assert list(tmp_path.iterdir()) == []


def test_output_appearing_during_run_keeps_results(tmp_path: Path) -> None:
    out = tmp_path / "run"
    with pytest.raises(OutputExistsError, match="kept in") as info, staged_run_dir(out) as stage:
        (stage / "result.txt").write_text("new")
        _make_old_run(out)  # another process wrote here meanwhile
    assert (out / "metrics.json").read_text() == '{"old": true}\n'
    assert (stage / "result.txt").read_text() == "new"
    assert str(stage) in str(info.value)


# ----------------------------------------------------------------------------- kill -9 half way

# A child that marks a new directory as a run does (`crestrl train --out` before its
# config.toml) and ends itself as kill -9 would, right after the first file of the directory
# is opened: no finally, no clean-up.
_MARK_AND_DIE = r"""
import builtins, os, sys
from pathlib import Path
from crestrl.io.rundir import mark_output

out = Path(sys.argv[1])

def inside(path):
    try:
        return Path(os.path.abspath(os.fspath(path))).parent == out
    except TypeError:  # a descriptor
        return False

def then_die(fn):
    def wrapped(path, *args, **kwargs):
        result = fn(path, *args, **kwargs)
        if inside(path):
            os._exit(137)
        return result
    return wrapped

builtins.open, os.open = then_die(builtins.open), then_die(os.open)
out.mkdir()
mark_output(out)
"""


def test_force_replaces_a_directory_killed_while_being_marked(tmp_path: Path) -> None:
    # The marker used to be written through a temporary (..crestrl.<hex>.tmp): killed between
    # its creation and its rename, the directory held that hidden file alone, and
    # `crestrl train --force` refused it as "not written by crestrl" (tools/kill_points.py).
    import subprocess
    import sys

    out = tmp_path / "run"
    res = subprocess.run(
        [sys.executable, "-c", _MARK_AND_DIE, str(out)], capture_output=True, text=True
    )
    assert res.returncode == 137, res.stderr
    assert [p.name for p in out.iterdir()], "killed before anything was written"
    check_can_write(out, force=True)  # refused before the fix
    remove_output(out)
    assert list(tmp_path.iterdir()) == []


class _Killed(BaseException):
    """Stands for kill -9: nothing catches it."""


class _Listing:
    """An os.scandir result listing MARKER first, as a file system may."""

    def __init__(self, entries: list[os.DirEntry[str]]) -> None:
        self._it = iter(sorted(entries, key=lambda e: e.name != MARKER))

    def __enter__(self) -> _Listing:
        return self

    def __exit__(self, *exc: object) -> None:
        pass

    def __iter__(self) -> _Listing:
        return self

    def __next__(self) -> os.DirEntry[str]:
        return next(self._it)

    def close(self) -> None:
        pass


@pytest.mark.parametrize("kill_at", [1, 2, 3])
def test_force_removal_killed_half_way_leaves_a_directory_force_replaces(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, kill_at: int
) -> None:
    # A run killed before its config.toml holds the marker and crestrl's hidden temporaries;
    # the --force that starts it again deletes them. Killed after the marker went and before
    # the rest, it left a directory the next --force refused: the marker now goes last.
    out = tmp_path / "run"
    out.mkdir()
    (out / MARKER).write_text("written by crestrl\n")
    for name in (".config.toml.0123456789ab.tmp", ".run.json.ba9876543210.tmp", "tb"):
        (out / name).mkdir() if name == "tb" else (out / name).write_text("half")
    real_scandir, real_unlink = os.scandir, os.unlink
    calls = {"n": 0}

    def unlink(path: object, *args: object, **kwargs: object) -> None:
        calls["n"] += 1
        if calls["n"] == kill_at:
            raise _Killed
        real_unlink(path, *args, **kwargs)  # type: ignore[arg-type]

    monkeypatch.setattr(os, "scandir", lambda p=".": _Listing(list(real_scandir(p))))
    monkeypatch.setattr(os, "unlink", unlink)
    with pytest.raises(_Killed):
        remove_output(out)
    monkeypatch.undo()
    check_can_write(out, force=True)  # refused before the fix for kill_at 2 and 3
    remove_output(out)
    assert not out.exists()
