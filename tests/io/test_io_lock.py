"""Run directory locks: one writer at a time, refused at once, released by any exit."""

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from crestrl.io.lock import RunDirBusyError, hold_lock, lock_path, locked
from crestrl.io.rundir import check_can_write, claim_run_dir, mark_output, staged_run_dir

HOLD = """
import sys, time
from crestrl.io.lock import hold_lock
hold_lock(sys.argv[1], "test holder")
print("held", flush=True)
time.sleep(600)
"""


def _holder(out: Path) -> subprocess.Popen:
    proc = subprocess.Popen(
        [sys.executable, "-c", HOLD, str(out)], stdout=subprocess.PIPE, text=True
    )
    assert proc.stdout is not None and proc.stdout.readline().strip() == "held"
    return proc


def test_second_process_is_refused_and_kill_9_releases(tmp_path):
    out = tmp_path / "runs" / "x"
    proc = _holder(out)
    try:
        with pytest.raises(RunDirBusyError, match=r"being written by another.*test holder"):
            hold_lock(out)
        with pytest.raises(RunDirBusyError), staged_run_dir(out):
            pass
        assert not out.exists()
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait()
    assert lock_path(out).exists()  # a kill leaves the file, but no lock
    with locked(out):
        assert lock_path(out).exists()
    assert not lock_path(out).exists()


def test_lock_is_reentrant_and_shared_by_spellings(tmp_path):
    out = tmp_path / "x"
    (tmp_path / "sub").mkdir()
    with locked(out):
        assert hold_lock(out) is None
        assert hold_lock(tmp_path / "sub" / ".." / "x") is None
        with claim_run_dir(out), staged_run_dir(out) as stage:
            (stage / "a").write_text("1")
    assert (out / "a").read_text() == "1"
    assert not lock_path(out).exists()


def test_claim_rechecks_the_output_under_the_lock(tmp_path):
    out = tmp_path / "x"
    out.mkdir()
    (out / "keep").write_text("1")
    with pytest.raises(FileExistsError, match="--force"), claim_run_dir(out):
        pass
    with pytest.raises(FileExistsError, match="not written by crestrl"):
        with claim_run_dir(out, force=True):
            pass
    mark_output(out)
    with claim_run_dir(out, force=True):
        pass
    assert (out / "keep").exists() and not lock_path(out).exists()


def test_unwritable_lock_place_is_one_clear_error(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("")
    with pytest.raises(Exception, match="cannot lock output directory") as info:
        hold_lock(blocker / "x")
    assert "\n" not in str(info.value)


def _cli(*args):
    return [sys.executable, "-m", "crestrl", *args]


TRAIN = [
    "leader_agent.memory_size=20000",
    "leader_agent.learning_starts=500",
    "leader_agent.hidden=[32, 32]",
    "train.n_worlds=8",
    "train.episode_max_steps=200",
    "train.total_env_steps=60000",
    "train.log_every=2000",
    "train.checkpoint_every=10",
    "train.eval_every=0",
]


def _together(cmds):
    procs = [
        subprocess.Popen(c, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True) for c in cmds
    ]
    refused = None
    while refused is None:
        for i, p in enumerate(procs):
            if p.poll() is not None:
                refused = i
                break
        time.sleep(0.05)
    other = procs[1 - refused]
    # The refused one ends while the other still works: it was refused at once.
    still_running = other.poll() is None
    _, err = procs[refused].communicate()
    _, err_other = other.communicate(timeout=600)
    return procs[refused].returncode, err, still_running, other.returncode, err_other


def test_two_trainings_into_one_run_directory(tmp_path):
    out = tmp_path / "run"
    flags = [x for s in TRAIN for x in ("--set", s)]
    cmd = _cli("train", "single_leader", "--out", str(out), "--quiet", *flags)
    code, err, at_once, other_code, other_err = _together([cmd, cmd])
    lines = err.strip().splitlines()
    assert code == 2 and len(lines) == 1 and "being written by another" in lines[0], err
    assert at_once and other_code == 0, other_err
    bodies = {}
    for name in ("episodes.csv", "progress.csv"):
        data = (out / name).read_bytes()
        rows = data.split(b"\r\n")
        assert rows[-1] == b"" and data.count(b"\n") == len(rows) - 1  # CRLF only
        assert rows[0] not in rows[1:-1]
        bodies[name] = [r.split(b",") for r in rows[1:-1]]
    steps = [int(r[0]) for r in bodies["progress.csv"]]
    assert steps == sorted(set(steps)), "progress.csv has repeated or interleaved rows"
    episodes = [int(r[0]) for r in bodies["episodes.csv"]]
    ends = [int(r[1]) for r in bodies["episodes.csv"]]
    assert len(set(episodes)) == len(episodes) and ends == sorted(ends), "episodes.csv mixes runs"
    assert not lock_path(out).exists()


@pytest.mark.skipif(not hasattr(signal, "SIGSTOP"), reason="POSIX only")
def test_two_simulations_into_one_directory(tmp_path):
    out = tmp_path / "sim"
    cmd = _cli("simulate", "leaders_cil", "--episodes", "3", "--out", str(out), "--quiet")
    # The second starts while the first, holding the lock, is stopped: started together on a
    # loaded machine, the two may not overlap at all (the first done before the second starts).
    first = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 120
    while not lock_path(out).exists() and first.poll() is None and time.monotonic() < deadline:
        time.sleep(0.01)
    first.send_signal(signal.SIGSTOP)
    try:
        assert lock_path(out).exists(), "the first simulation never took the lock"
        second = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
        at_once = first.poll() is None
    finally:
        first.send_signal(signal.SIGCONT)
    _, other_err = first.communicate(timeout=600)
    code, err, other_code = second.returncode, second.stderr, first.returncode
    lines = err.strip().splitlines()
    assert code == 2 and len(lines) == 1 and "being written by another" in lines[0], err
    assert at_once and other_code == 0, other_err
    assert (out / "summary.json").is_file() and (out / "arrivals.csv").is_file()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["sim"]  # no staging or lock left


@pytest.mark.skipif(not hasattr(os, "fork"), reason="POSIX only")
def test_resume_is_refused_while_the_run_trains(tmp_path):
    out = tmp_path / "run"
    proc = _holder(out)
    try:
        res = subprocess.run(
            _cli("train", "--resume", str(out)), capture_output=True, text=True, timeout=120
        )
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait()
    assert res.returncode == 2 and "being written by another" in res.stderr
    assert len(res.stderr.strip().splitlines()) == 1


@pytest.mark.parametrize("command", ["simulate", "evaluate", "demo", "reproduce", "train"])
def test_every_writer_is_refused_before_its_work(tmp_path, command):
    out = tmp_path / "out"
    run = tmp_path / "trained"
    run.mkdir()
    (run / "config.toml").write_text("seed = 0\n")
    args = {
        "simulate": ["simulate", "single_leader", "--episodes", "50", "--quiet"],
        "evaluate": ["evaluate", str(run), "--episodes", "50", "--quiet"],
        "demo": ["demo", "--episodes", "50", "--quiet"],
        "reproduce": ["reproduce", "fig5", "--quick"],
        "train": ["train", "single_leader", "--quiet"],
    }[command]
    proc = _holder(out)
    try:
        res = subprocess.run(
            _cli(*args, "--out", str(out)), capture_output=True, text=True, timeout=120
        )
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait()
    lines = res.stderr.strip().splitlines()
    assert res.returncode == 2 and len(lines) == 1 and "being written by another" in lines[0]
    assert not out.exists()


def test_a_full_directory_another_process_writes_is_named_busy(tmp_path):
    # The early check of a command sees the directory the other writer already filled: it
    # names that writer rather than a full directory.
    out = tmp_path / "run"
    out.mkdir()
    (out / "progress.csv").write_text("x")
    holder = subprocess.Popen(
        [
            sys.executable,
            "-c",
            "import sys, time; from crestrl.io.lock import hold_lock; hold_lock(sys.argv[1]); "
            "print('held', flush=True); time.sleep(60)",
            str(out),
        ],
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        assert holder.stdout is not None and holder.stdout.readline().strip() == "held"
        with pytest.raises(RunDirBusyError, match="being written by another"):
            check_can_write(out)
    finally:
        holder.kill()
        holder.wait()
    with pytest.raises(FileExistsError, match="--force"):
        check_can_write(out)
