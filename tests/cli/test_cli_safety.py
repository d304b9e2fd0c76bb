"""Issue 31 through the command line: ``--force`` replaces only what crestrl wrote, resume does
not write through links, and names read from files cannot lead outside their directory. Every
refusal is one line on stderr, exit code 2, and leaves what is there untouched."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from crestrl.cli import main
from crestrl.config import load_config

# Each command with --force, with what it needs besides --out OUT --force.
FORCE_COMMANDS = {
    "simulate": ["simulate", "single_leader", "--episodes", "1", "--quiet"],
    "train": ["train", "single_leader", "--set", "train.total_env_steps=10", "--quiet"],
    "sweep": ["sweep", "single_leader", "--grid", "train.total_env_steps=10,20", "--quiet"],
    "evaluate": ["evaluate", "--pretrained", "single_leader", "--quiet"],
    "demo": ["demo", "--train-steps", "10", "--episodes", "1", "--eval-episodes", "1", "--quiet"],
    "reproduce": ["reproduce", "fig5", "--rule-only", "--quick"],
    "bench": ["bench", "--smoke", "--quiet"],
    "export-pretrained": ["export-pretrained", "REPRO"],
}


def _foreign(d: Path) -> Path:
    d.mkdir(parents=True, exist_ok=True)
    (d / "thesis.tex").write_text("years of work")
    (d / ".bashrc").write_text("export PATH")
    return d


def _files(d: Path) -> dict[str, bytes]:
    return {str(p.relative_to(d)): p.read_bytes() for p in sorted(d.rglob("*")) if p.is_file()}


def _refused(argv: list[str], capsys) -> str:
    code = main(argv)
    err = capsys.readouterr().err
    assert code == 2, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in err, err
    return lines[0]


def _argv(command: str, out: Path | str, tmp_path: Path) -> list[str]:
    argv = [a.replace("REPRO", str(tmp_path)) for a in FORCE_COMMANDS[command]]
    return [*argv, "--out", str(out), "--force"]


@pytest.mark.parametrize("command", sorted(FORCE_COMMANDS))
def test_force_never_deletes_a_foreign_directory(tmp_path, capsys, command):
    if command == "evaluate":
        pytest.importorskip("torch")
    home = _foreign(tmp_path / "home")
    before = _files(home)
    line = _refused(_argv(command, home, tmp_path), capsys)
    assert "was not written by crestrl" in line, line
    assert _files(home) == before


@pytest.mark.parametrize("command", ["simulate", "train", "sweep", "reproduce", "bench"])
def test_force_never_replaces_the_current_directory_a_parent_or_home(
    tmp_path, capsys, monkeypatch, command
):
    work = tmp_path / "a" / "b"
    home = tmp_path / "home"
    for d in (work, home):
        _foreign(d)
        (d / "run.json").write_text(json.dumps({"environment": {"crestrl": "0"}}))  # even so
    monkeypatch.chdir(work)
    monkeypatch.setenv("HOME", str(home))
    before = _files(tmp_path)
    for out, why in (
        (".", "is the current directory"),
        (tmp_path / "a", "contains the current directory"),
        (home, "is the home directory"),
    ):
        assert why in _refused(_argv(command, out, tmp_path), capsys)
    # (reproduce keeps the lock of its output until the process exits, beside it)
    after = {k: v for k, v in _files(tmp_path).items() if not k.endswith(".lock")}
    assert after == before


def test_force_still_replaces_a_run_crestrl_wrote(tmp_path, capsys):
    out = tmp_path / "run"
    argv = ["simulate", "single_leader", "--episodes", "1", "--quiet", "--out", str(out)]
    assert main(argv) == 0
    (out / "stale.txt").write_text("from the old run")
    assert main([*argv, "--force"]) == 0
    assert not (out / "stale.txt").exists() and (out / "summary.json").is_file()


def _run_dir(tmp_path: Path) -> Path:
    run = tmp_path / "run"
    run.mkdir()
    # tiny, should a resume ever start
    cfg = load_config("single_leader", ["train.total_env_steps=10", "train.eval_every=0"])
    (run / "config.toml").write_text(cfg.to_toml())
    return run


def test_resume_refuses_a_linked_final_directory(tmp_path, capsys):
    pytest.importorskip("torch")
    run = _run_dir(tmp_path)
    elsewhere = _foreign(tmp_path / "elsewhere")
    before = _files(elsewhere)
    (run / "final").symlink_to(elsewhere)
    line = _refused(["train", "--resume", str(run), "--quiet"], capsys)
    assert "final is a symbolic link" in line, line
    assert _files(elsewhere) == before


def test_resume_refuses_a_linked_file(tmp_path, capsys):
    pytest.importorskip("torch")
    run = _run_dir(tmp_path)
    victim = tmp_path / "victim.txt"
    victim.write_text("precious")
    (run / "progress.csv").symlink_to(victim)
    line = _refused(["train", "--resume", str(run), "--quiet"], capsys)
    assert "progress.csv is a symbolic link" in line, line
    assert victim.read_text() == "precious"


def test_a_lock_path_that_is_a_link_is_refused(tmp_path, capsys):
    victim = tmp_path / "victim.txt"
    victim.write_text("precious")
    (tmp_path / ".run.lock").symlink_to(victim)
    argv = ["simulate", "single_leader", "--episodes", "1", "--quiet"]
    line = _refused([*argv, "--out", str(tmp_path / "run")], capsys)
    assert "symbolic link" in line, line
    assert victim.read_text() == "precious" and not (tmp_path / "run").exists()


@pytest.mark.parametrize("key", ["seed0/../../../X", "/ABS/X", "seed0", "../x/y"])
def test_export_refuses_run_keys_that_leave_the_set(tmp_path, capsys, key):
    key = key.replace("/ABS", str(tmp_path))
    source = tmp_path / "repro"
    source.mkdir()
    report = {"runs": {key: "runs/seed0/x"}, "train_seeds": [1], "budget": "tiny", "seed": 5}
    (source / "report.json").write_text(json.dumps(report))
    line = _refused(["export-pretrained", str(source), "--out", str(tmp_path / "set")], capsys)
    assert "is not PREFIX/STAGE of plain names" in line, line
    assert sorted(p.name for p in tmp_path.iterdir()) == ["repro"]


def _outside_actors(tmp_path: Path) -> tuple[Path, str]:
    """An actor directory outside the set, with a manifest that verifies, and its sha256."""
    from crestrl.io.manifest import file_sha256, write_manifest
    from crestrl.training.actors import ACTORS_FORMAT, ACTORS_KIND

    actors = tmp_path / "X"
    actors.mkdir()
    (actors / "config.toml").write_text(load_config("single_leader").to_toml())
    write_manifest(actors, kind=ACTORS_KIND, version=ACTORS_FORMAT)
    return actors, file_sha256(actors / "manifest.json")


@pytest.mark.parametrize(
    ("key", "where", "fragment"),
    [
        ("seed0/single_leader", "../X", "not a plain relative name"),
        ("seed0/single_leader", "ABS", "not a plain relative name"),
        ("seed0/single_leader", "seed0/single_leader", "leads outside"),  # seed0 links out
        ("../../single_leader", "seed9/x", "is not PREFIX/STAGE"),
    ],
)
def test_a_pretrained_index_cannot_point_outside_the_set(tmp_path, capsys, key, where, fragment):
    pytest.importorskip("torch")
    actors, digest = _outside_actors(tmp_path)
    where = where.replace("ABS", str(actors))
    pset = tmp_path / "set"
    pset.mkdir()
    (pset / "seed0").symlink_to(tmp_path)  # seed0/single_leader is outside, through a link
    (tmp_path / "single_leader").symlink_to(actors)
    meta = {
        "kind": "crestrl-pretrained",
        "format": 1,
        "budget": "tiny",
        "seed": 1,
        "train_seeds": [1],
        "runs": {key: where},
        "manifests": {where: digest},
    }
    (pset / "pretrained.json").write_text(json.dumps(meta))
    argv = ["evaluate", "--pretrained", "single_leader", "--pretrained-dir", str(pset)]
    line = _refused([*argv, "--out", str(tmp_path / "ev"), "--quiet"], capsys)
    assert fragment in line, line
    assert not (tmp_path / "ev").exists()
