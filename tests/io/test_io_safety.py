"""Safe with what others hand you: --force replaces only crestrl's outputs, no write follows a
link, and names read from files stay inside their directory (issue 31)."""

from __future__ import annotations

import json
import os
from pathlib import Path

import pytest

from crestrl.errors import CrestrlError, OutputExistsError
from crestrl.io import UnsafePathError, atomic, inside, staged_run_dir, write_path
from crestrl.io.lock import hold_lock, lock_path, locked
from crestrl.io.manifest import ManifestError, verify_manifest, write_manifest
from crestrl.io.paths import refuse_links
from crestrl.io.rundir import (
    MARKER,
    check_can_write,
    check_replaceable,
    is_crestrl_output,
    mark_output,
    remove_output,
)


def _foreign(d: Path) -> Path:
    """A directory someone else owns: a thesis and a .bashrc."""
    d.mkdir(parents=True)
    (d / "thesis.tex").write_text("years of work")
    (d / ".bashrc").write_text("export PATH")
    return d


def _files(d: Path) -> dict[str, bytes]:
    return {str(p.relative_to(d)): p.read_bytes() for p in sorted(d.rglob("*")) if p.is_file()}


# -- 1. --force replaces only what crestrl wrote


def test_force_refuses_a_foreign_directory(tmp_path: Path) -> None:
    home = _foreign(tmp_path / "someone")
    before = _files(home)
    with pytest.raises(OutputExistsError, match="was not written by crestrl") as info:
        check_can_write(home, force=True)
    assert "\n" not in str(info.value) and "choose another --out" in str(info.value)
    with pytest.raises(OutputExistsError, match="not written by crestrl"):
        with staged_run_dir(home, force=True) as stage:
            (stage / "x").write_text("new")
    with pytest.raises(OutputExistsError):
        remove_output(home)
    assert _files(home) == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["someone"]  # no staging left


def test_force_refuses_a_file_and_a_link(tmp_path: Path) -> None:
    (tmp_path / "notes.txt").write_text("keep")
    with pytest.raises(OutputExistsError, match="is a file"):
        check_can_write(tmp_path / "notes.txt", force=True)
    target = tmp_path / "run"
    target.mkdir()
    mark_output(target)
    (tmp_path / "link").symlink_to(target)
    with pytest.raises(OutputExistsError, match="symbolic link"):
        check_can_write(tmp_path / "link", force=True)
    assert (tmp_path / "notes.txt").read_text() == "keep" and (target / MARKER).is_file()


def test_force_replaces_what_crestrl_wrote(tmp_path: Path) -> None:
    out = tmp_path / "run"
    with staged_run_dir(out) as stage:
        (stage / "old.txt").write_text("old")
    assert (out / MARKER).is_file() and is_crestrl_output(out)  # every staged dir is marked
    with staged_run_dir(out, force=True) as stage:
        (stage / "new.txt").write_text("new")
    assert sorted(p.name for p in out.iterdir()) == [MARKER, "new.txt"]


@pytest.mark.parametrize(
    ("record", "content"),
    [
        ("run.json", {"environment": {"crestrl": "0"}}),
        ("report.json", {"claims": []}),
        ("pretrained.json", {"kind": "crestrl-pretrained"}),
        ("sweep.json", {"base_config": "", "grid": []}),
        ("bench.json", {"format": 1, "level": "full"}),
        ("summary.json", {"actor": "online"}),
    ],
)
def test_records_written_before_the_marker_count(tmp_path: Path, record: str, content: dict):
    out = tmp_path / "old"
    out.mkdir()
    (out / "data.csv").write_text("1\n")
    (out / record).write_text(json.dumps(content))
    check_replaceable(out)
    (out / record).write_text("[1, 2]")  # a file of that name that is no crestrl record
    with pytest.raises(OutputExistsError, match="not written by crestrl"):
        check_replaceable(out)


def test_the_kept_results_of_the_repository_are_replaceable() -> None:
    root = Path(__file__).resolve().parents[2]
    for kept in ("docs/results", "docs/results/bench", "src/crestrl/pretrained/agents"):
        if (root / kept).is_dir():
            assert is_crestrl_output(root / kept), kept


def test_never_the_current_directory_a_parent_or_home(tmp_path: Path, monkeypatch) -> None:
    run = tmp_path / "a" / "b"
    run.mkdir(parents=True)
    mark_output(run)
    mark_output(tmp_path / "a")
    monkeypatch.chdir(run)
    for out, why in ((Path("."), "is the current directory"), (run, "is the current directory")):
        with pytest.raises(OutputExistsError, match=why):
            check_can_write(out, force=True)
    with pytest.raises(OutputExistsError, match="contains the current directory"):
        check_can_write(tmp_path / "a", force=True)
    with pytest.raises(OutputExistsError, match="contains the current directory"):
        check_can_write(Path("/"), force=True)
    home = _foreign(tmp_path / "home")
    mark_output(home)  # even marked
    monkeypatch.setenv("HOME", str(home))
    with pytest.raises(OutputExistsError, match="is the home directory"):
        check_can_write(home, force=True)
    with pytest.raises(OutputExistsError, match="is the current directory"):
        with staged_run_dir(".", force=True) as stage:
            (stage / "x").write_text("1")
    assert sorted(p.name for p in run.iterdir()) == [MARKER] and os.getcwd() == str(run)


def test_force_refused_when_the_output_changed_during_the_run(tmp_path: Path) -> None:
    out = tmp_path / "run"
    with pytest.raises(OutputExistsError, match="kept in"):
        with staged_run_dir(out, force=True) as stage:
            (stage / "result.txt").write_text("new")
            _foreign(out)  # someone else's directory appeared meanwhile
    assert (out / "thesis.tex").read_text() == "years of work"
    assert (stage / "result.txt").read_text() == "new"


# -- 2. writes do not follow links


def test_lock_refuses_a_link_and_leaves_its_target(tmp_path: Path) -> None:
    victim = tmp_path / "victim.txt"
    victim.write_text("precious")
    out = tmp_path / "x"
    lock_path(out).symlink_to(victim)
    with pytest.raises(CrestrlError, match="symbolic link") as info:
        hold_lock(out)
    assert "\n" not in str(info.value)
    assert victim.read_text() == "precious" and lock_path(out).is_symlink()


def test_lock_refuses_a_foreign_file_untouched(tmp_path: Path) -> None:
    out = tmp_path / "x"
    lock_path(out).write_text("my own notes\nnot a lock\n")
    with pytest.raises(CrestrlError, match="is not a crestrl lock file"):
        hold_lock(out)
    assert lock_path(out).read_text() == "my own notes\nnot a lock\n"
    os.mkfifo(lock_path(tmp_path / "y"))  # no hang either
    with pytest.raises(CrestrlError, match="not a regular file"):
        hold_lock(tmp_path / "y")


def test_lock_takes_over_a_stale_crestrl_lock(tmp_path: Path) -> None:
    out = tmp_path / "x"
    lock_path(out).write_text("pid 999999: crestrl sweep\n")
    with locked(out, note="new"):
        assert lock_path(out).read_text() == f"pid {os.getpid()}: new\n"
    assert not lock_path(out).exists()


def test_write_path_refuses_links_below_the_root(tmp_path: Path) -> None:
    run, elsewhere = tmp_path / "run", tmp_path / "elsewhere"
    run.mkdir()
    elsewhere.mkdir()
    (run / "final").symlink_to(elsewhere)
    (tmp_path / "victim").write_text("precious")
    (run / "progress.csv").symlink_to(tmp_path / "victim")
    with pytest.raises(UnsafePathError, match="final is a symbolic link"):
        atomic.write_json(run / "final" / "training.json", {}, inside=run)
    with pytest.raises(UnsafePathError, match="symbolic link"):
        write_path(run, "progress.csv")
    with pytest.raises(UnsafePathError, match="not a path inside"):
        write_path(run, "../victim")
    with pytest.raises(UnsafePathError, match=r"cannot resume .*final is a symbolic link"):
        refuse_links(run, f"cannot resume {run}")
    assert list(elsewhere.iterdir()) == [] and (tmp_path / "victim").read_text() == "precious"
    assert write_path(run, "new/x.json") == run / "new" / "x.json"
    assert write_path(run, run / "a.csv") == run / "a.csv"
    # Without inside= an atomic write still replaces a link rather than writing through it.
    atomic.write_text(run / "progress.csv", "new")
    assert not (run / "progress.csv").is_symlink()
    assert (tmp_path / "victim").read_text() == "precious"


# -- 3. names from files


@pytest.mark.parametrize(
    "name", ["../x", "seed0/../../x", "/etc/passwd", "", ".", "a//b", ".hidden", 3, None]
)
def test_inside_refuses_names_that_are_not_plain(tmp_path: Path, name: object) -> None:
    with pytest.raises(UnsafePathError, match="is not a plain relative name") as info:
        inside(tmp_path, name, what="report.json: run key")
    assert str(info.value).startswith("report.json: run key") and "\n" not in str(info.value)


def test_inside_refuses_a_link_out_and_accepts_plain_names(tmp_path: Path) -> None:
    (tmp_path / "root").mkdir()
    (tmp_path / "out").mkdir()
    (tmp_path / "root" / "seed0").symlink_to(tmp_path / "out")
    with pytest.raises(UnsafePathError, match="leads outside"):
        inside(tmp_path / "root", "seed0/single_leader")
    assert inside(tmp_path / "root", "budget2x/leaders_coa") == (
        tmp_path / "root" / "budget2x" / "leaders_coa"
    )


def test_manifest_names_stay_inside(tmp_path: Path) -> None:
    d = tmp_path / "actors"
    d.mkdir()
    (d / "a.npz").write_bytes(b"1")
    write_manifest(d, kind="k", version=1)
    manifest = json.loads((d / "manifest.json").read_text())
    entry = manifest["files"]["a.npz"]
    (tmp_path / "secret").write_bytes(b"1")
    for name in ("../secret", str(tmp_path / "secret")):
        manifest["files"] = {name: entry}
        (d / "manifest.json").write_text(json.dumps(manifest))
        with pytest.raises(ManifestError, match="not a plain relative name"):
            verify_manifest(d, kind="k", version=1)
    (d / "link.npz").symlink_to(tmp_path / "secret")
    manifest["files"] = {"link.npz": entry}
    (d / "manifest.json").write_text(json.dumps(manifest))
    with pytest.raises(ManifestError, match="leads outside"):
        verify_manifest(d, kind="k", version=1)
