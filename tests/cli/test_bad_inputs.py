"""Bad input end to end: one line on stderr, exit 2, nothing written, refused before any work.

Each case calls :func:`crestrl.cli.main` in this process with the experiments replaced by a
sentinel that fails the test if the work starts, so "refused before any work" is checked, not
assumed. A few cases also run in a subprocess to see that no traceback reaches the user.
"""

import errno
import json
import os
import subprocess
import sys
import tempfile

import pytest

import crestrl.config
from crestrl.cli import main

GIB = 2**30
TINY_TRAIN = [
    "--set",
    "train.total_env_steps=2000",
    "--set",
    "train.n_worlds=4",
    "--set",
    "train.episode_max_steps=100",
    "--set",
    "leader_agent.memory_size=2000",
    "--set",
    "leader_agent.learning_starts=500",
    "--quiet",
]


class WorkStarted(AssertionError):
    pass


@pytest.fixture
def no_work(monkeypatch):
    """Fail the test if a command gets past its checks into the work itself."""
    import crestrl.commands.demo as demo
    import crestrl.commands.runs as runs

    def started(*args, **kwargs):
        raise WorkStarted("the work started before the bad input was refused")

    for name in ("write_simulation", "train_command", "evaluate_command"):
        monkeypatch.setattr(runs, name, started)
    monkeypatch.setattr(demo, "run_demo", started)


def _listing(root):
    return sorted(str(p.relative_to(root)) for p in root.rglob("*"))


def _refused(capsys, tmp_path, args, *fragments):
    """Run ``args``; check exit 2, one stderr line holding ``fragments``, nothing written."""
    before = _listing(tmp_path)
    code = main(args)
    err = capsys.readouterr().err
    assert code == 2, err
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("crestrl: error: ")
    for fragment in fragments:
        assert fragment in lines[0], lines[0]
    assert _listing(tmp_path) == before
    return lines[0]


@pytest.fixture
def fake_run(tmp_path):
    """A directory evaluate accepts as a run (its checks need only the config)."""
    run = tmp_path / "run"
    run.mkdir()
    (run / "config.toml").write_text(crestrl.config.load_config("single_leader").to_toml())
    return run


def test_config_with_a_byte_that_is_not_utf8(tmp_path, capsys, no_work):
    cfg = tmp_path / "bad.toml"
    cfg.write_bytes(b"seed = 1\n[box]\nsize = 10.0 # \xff\n")
    out = str(tmp_path / "out")
    _refused(capsys, tmp_path, ["simulate", str(cfg), "--out", out], "not UTF-8", "0xff")


@pytest.mark.parametrize("name", ["scenario.toml", "scenario"])
def test_config_path_that_is_a_directory(tmp_path, capsys, no_work, name):
    (tmp_path / name).mkdir()
    args = ["simulate", str(tmp_path / name), "--out", str(tmp_path / "out")]
    line = _refused(capsys, tmp_path, args, "is a directory")
    assert "does not exist" not in line


@pytest.mark.parametrize(
    ("override", "fragments"),
    [
        ("box.size=1e308", ["box.size / grid.spacing", "at most"]),
        ("box.size=inf", ["box.size", "finite"]),
        ("physics.dt=50", ["physics.dt", "<= 0.15 (contacts", "from dt = 0.2"]),
        ("c3a.dt=1e-9", ["physics.dt / c3a.dt", "at most"]),
        ("sdf1.warmup_time=1e9", ["sdf1.warmup_time", "steady state"]),
        ("sdf1.dt=1e-12", ["sdf1.warmup_time / sdf1.dt", "at most"]),
    ],
)
def test_config_values_out_of_bounds(tmp_path, capsys, no_work, override, fragments):
    args = ["simulate", "single_leader", "--set", override, "--out", str(tmp_path / "out")]
    _refused(capsys, tmp_path, args, *fragments)


@pytest.mark.parametrize(
    ("scenario", "override"),
    [
        ("single_leader", "c3a.scheme=window"),
        ("leaders_coa", "c3a.scheme=coarse"),
        ("leaders_coa", "c3a.window_half_width=3"),
    ],
)
def test_simulate_refuses_fields_it_would_not_use(tmp_path, capsys, no_work, scenario, override):
    """simulate always runs on the paper's fields: a cheap scheme is refused, never dropped."""
    args = ["simulate", scenario, "--set", override, "--out", str(tmp_path / "out")]
    _refused(capsys, tmp_path, args, f"--set {override}", "paper's C3a fields")


def test_simulate_takes_the_paper_scheme(tmp_path, no_work):
    """c3a.scheme=paper is what simulate runs anyway: accepted (it reaches the work)."""
    args = ["simulate", "single_leader", "--set", "c3a.scheme=paper", "--out", str(tmp_path / "o")]
    with pytest.raises(WorkStarted):
        main(args)


def test_a_box_too_big_for_memory_names_the_estimate(tmp_path, capsys, no_work, monkeypatch):
    monkeypatch.setattr(crestrl.config, "available_memory", lambda: 16 * GIB)
    args = ["simulate", "single_leader", "--set", "box.size=20000"]
    line = _refused(capsys, tmp_path, [*args, "--out", str(tmp_path / "out")], "fields")
    assert "needs about 894 GiB of memory" in line and "the 16 GiB available" in line
    # The same box at a coarser grid fits: the estimate follows the config, not the key.
    monkeypatch.setattr(crestrl.config, "available_memory", lambda: 1000 * GIB)
    with pytest.raises(WorkStarted):
        main([*args, "--out", str(tmp_path / "out")])


def test_too_many_episodes_are_refused_by_their_memory(tmp_path, capsys, no_work, monkeypatch):
    # At most 10^6 episodes (limits before work); on a small machine even those do not fit.
    monkeypatch.setattr(crestrl.config, "available_memory", lambda: GIB // 8)
    args = ["simulate", "single_leader", "--episodes", "1000000"]
    _refused(capsys, tmp_path, [*args, "--out", str(tmp_path / "o")], "needs about", "episodes")


@pytest.mark.parametrize(
    ("override", "part"),
    [
        ("leader_agent.memory_size=100000000", "replay memory"),
        ("leader_agent.hidden=[2048,2048]", "networks"),
    ],
)
def test_train_refuses_what_cannot_fit_before_writing(
    tmp_path, capsys, no_work, monkeypatch, override, part
):
    # Sizes within the limits (tests/cli/test_cli_limits.py) that a 256 MiB machine cannot hold.
    monkeypatch.setattr(crestrl.config, "available_memory", lambda: GIB // 4)
    out = tmp_path / "run"
    args = ["train", "single_leader", "--set", override, "--out", str(out), "--quiet"]
    _refused(capsys, tmp_path, args, "train needs about", part, "available")
    assert not out.exists()


def test_train_memory_size_must_be_an_integer(tmp_path, capsys, no_work):
    args = ["train", "single_leader", "--set", "leader_agent.memory_size=1e11"]
    _refused(capsys, tmp_path, [*args, "--out", str(tmp_path / "r")], "must be an integer")


def _commands(tmp_path, run, out):
    return {
        "simulate": ["simulate", "single_leader", "--episodes", "2", "--out", out],
        "train": ["train", "single_leader", "--out", out],
        "evaluate": ["evaluate", str(run), "--episodes", "2", "--out", out],
        "demo": ["demo", "--out", out],
    }


@pytest.mark.parametrize("command", ["simulate", "train", "evaluate", "demo"])
def test_out_below_a_file(tmp_path, capsys, no_work, fake_run, command):
    (tmp_path / "file").write_text("keep")
    args = _commands(tmp_path, fake_run, str(tmp_path / "file" / "sub"))[command]
    _refused(capsys, tmp_path, args, f"{tmp_path / 'file'} is not a directory")
    assert (tmp_path / "file").read_text() == "keep"


@pytest.mark.parametrize("command", ["simulate", "train", "evaluate", "demo"])
@pytest.mark.parametrize(
    ("code", "cause"),
    [(errno.EROFS, "Read-only file system"), (errno.EACCES, "Permission denied")],
)
def test_out_that_cannot_be_written(
    tmp_path, capsys, no_work, fake_run, monkeypatch, command, code, cause
):
    def refuse(*args, dir=None, **kwargs):
        raise OSError(code, os.strerror(code), dir)

    monkeypatch.setattr(tempfile, "mkstemp", refuse)
    args = _commands(tmp_path, fake_run, str(tmp_path / "deep" / "out"))[command]
    _refused(capsys, tmp_path, args, f"cannot write output {tmp_path / 'deep' / 'out'}", cause)


@pytest.mark.skipif(os.geteuid() == 0, reason="root may write into a read-only directory")
def test_out_in_a_read_only_directory(tmp_path, capsys, no_work):
    locked = tmp_path / "locked"
    locked.mkdir()
    locked.chmod(0o555)
    try:
        args = ["simulate", "single_leader", "--out", str(locked / "out")]
        _refused(capsys, tmp_path, args, "Permission denied")
    finally:
        locked.chmod(0o755)


def test_refusals_reach_the_user_without_a_traceback(tmp_path):
    cfg = tmp_path / "bad.toml"
    cfg.write_bytes(b"\xff")
    for args in (
        ["simulate", str(cfg)],
        ["simulate", "single_leader", "--set", "box.size=1e308"],
        ["simulate", "single_leader", "--set", "physics.dt=50"],
        ["train", "single_leader", "--set", "leader_agent.hidden=[200000,200000]"],
    ):
        proc = subprocess.run(
            [sys.executable, "-m", "crestrl", *args, "--out", str(tmp_path / "out")],
            capture_output=True,
            text=True,
            timeout=120,
        )
        assert proc.returncode == 2, proc.stderr
        assert proc.stderr.count("\n") == 1 and "Traceback" not in proc.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad.toml"]


# ------------------------------------------------------------------ write errors during work


def _no_space(monkeypatch, code=errno.ENOSPC):
    """Every fsync fails as on a full (or read-only) disk: the error a write meets last."""

    def fail(fd):
        raise OSError(code, os.strerror(code))

    monkeypatch.setattr(os, "fsync", fail)


@pytest.mark.parametrize(
    ("code", "cause"),
    [(errno.ENOSPC, "No space left on device"), (errno.EROFS, "Read-only file system")],
)
def test_simulate_write_error_keeps_the_previous_output(tmp_path, capsys, monkeypatch, code, cause):
    out = tmp_path / "sim"
    args = ["simulate", "single_leader", "--episodes", "3", "--out", str(out), "--quiet"]
    assert main(args) == 0
    capsys.readouterr()
    before = {p: p.read_bytes() for p in out.rglob("*") if p.is_file()}
    _no_space(monkeypatch, code)
    code_ = main([*args, "--force", "--set", "seed=4"])
    err = capsys.readouterr().err
    assert code_ == 2
    assert err.count("\n") == 1 and err.startswith(f"crestrl: error: cannot write {out}: {cause}")
    assert {p: p.read_bytes() for p in out.rglob("*") if p.is_file()} == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["sim"]


def test_evaluate_write_error_keeps_the_previous_output(tmp_path, capsys, monkeypatch):
    run = tmp_path / "run"
    assert main(["train", "single_leader", "--out", str(run), *TINY_TRAIN]) == 0
    ev = ["evaluate", str(run), "--episodes", "2", "--quiet"]
    assert main(ev) == 0
    capsys.readouterr()
    summary = (run / "eval" / "summary.json").read_bytes()
    _no_space(monkeypatch)
    assert main([*ev, "--force", "--seed", "9"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1
    assert err.startswith(f"crestrl: error: cannot write {run / 'eval'}: No space left on device")
    assert (run / "eval" / "summary.json").read_bytes() == summary
    assert json.loads(summary)["arrival_steps"]
    assert not [p for p in run.iterdir() if p.name.startswith(".eval")]


def test_an_episode_that_blows_up_stops_with_an_error(tmp_path, capsys, monkeypatch):
    """A state that leaves the box or stops being finite ends the run in one line."""
    import numpy as np

    import crestrl.world.world as world_module

    step = world_module.World.step

    def unstable(self, *args, **kwargs):
        out = step(self, *args, **kwargs)
        if self.step_count.max() >= 5:
            self.positions[0, 0] = np.nan
        return out

    monkeypatch.setattr(world_module.World, "step", unstable)
    out = tmp_path / "out"
    args = ["simulate", "single_leader", "--episodes", "2", "--out", str(out), "--quiet"]
    assert main(args) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "blew up at step 5" in err and "physics.dt" in err
    assert list(tmp_path.iterdir()) == []
