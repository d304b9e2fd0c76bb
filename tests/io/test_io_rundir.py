"""Staged run directories: refuse before touching anything, replace atomically, clean up."""

from __future__ import annotations

from pathlib import Path

import pytest

from crestrl.errors import CrestrlError, OutputExistsError
from crestrl.io import check_can_write, staged_run_dir
from crestrl.io.rundir import MARKER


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
