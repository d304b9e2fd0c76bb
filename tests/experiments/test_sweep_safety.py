"""A sweep directory handed over by someone else: nothing in it is unpickled (Ray Tune's state
included), and the run names and paths its records give are checked before they are used."""

import csv
import json
import os
import pickle
import shutil

import pytest

from crestrl.cli import main
from crestrl.errors import CrestrlError
from crestrl.experiments.sweep import run_path

TINY = [
    "train.total_env_steps=600",
    "train.n_worlds=4",
    "train.action_repeat=4",
    "episode.max_steps=80",
    "train.log_every=600",
    "leader_agent.learning_starts=40",
    "leader_agent.memory_size=1000",
    "leader_agent.batch_size=16",
    "leader_agent.action=direction",
]


def sweep_args(out, *extra):
    sets = [a for s in TINY for a in ("--set", s)]
    grid = ["--grid", "leader_agent.actor_lr=1e-3,1e-2"]
    common = ["--eval-episodes", "4", "--quiet"]
    return ["sweep", "single_leader", *sets, *grid, *common, "--out", str(out), *extra]


def read_rows(out):
    with open(out / "sweep.csv", newline="") as fh:
        return list(csv.DictReader(fh))


@pytest.fixture(scope="module")
def finished_sweep(tmp_path_factory):
    """A finished two-run sweep (local pool), copied by each test that changes it."""
    out = tmp_path_factory.mktemp("safety") / "sweep"
    assert main(sweep_args(out, "--jobs", "1")) == 0
    return out


@pytest.fixture
def sweep(finished_sweep, tmp_path):
    out = tmp_path / "sweep"
    shutil.copytree(finished_sweep, out, symlinks=True)
    return out


class _Payload:
    """Unpickling it creates the file ``marker``: the sign that code from the directory ran."""

    def __init__(self, marker):
        self.marker = str(marker)

    def __reduce__(self):
        return (open, (self.marker, "w"))


# Every file Ray Tune reads back from an experiment folder (Tuner.restore, the experiment
# state, the trial parameters, errors and function checkpoints), in both folders earlier
# crestrl versions made (DIR/ray/tune-0, tune-1).
TUNE_FILES = [
    "tuner.pkl",
    "trainable.pkl",
    "experiment_state-2025-01-01_00-00-00.json",
    "basic-variant-state-2025-01-01_00-00-00.json",
    "search_gen_state-2025-01-01_00-00-00.json",
    ".validate_storage_marker",
    "trial_0/params.pkl",
    "trial_0/error.pkl",
    "trial_0/checkpoint_000000/_dict_checkpoint.pkl",
    "trial_0/checkpoint_000000/.metadata.pkl",
]


def _listing(root):
    return sorted((str(p.relative_to(root)), p.stat().st_size) for p in root.rglob("*"))


@pytest.mark.ray
def test_ray_resume_unpickles_nothing_from_the_sweep_directory(sweep, tmp_path, ray_procs, capsys):
    marker = tmp_path / "payload-ran"
    payload = pickle.dumps(_Payload(marker))
    probe = tmp_path / "probe"
    pickle.loads(pickle.dumps(_Payload(probe)))  # the payload does run when unpickled
    assert probe.exists()
    for folder in ("tune-0", "tune-1"):
        for name in TUNE_FILES:
            path = sweep / "ray" / folder / name
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_bytes(payload)
    (sweep / "ray" / "tuner.pkl").write_bytes(payload)
    planted = _listing(sweep / "ray")
    # one run left to do: the sweep was killed after its first
    shutil.rmtree(sweep / "runs" / "c001_s00")
    kept = (sweep / "runs" / "c000_s00" / "trial.json").stat().st_mtime_ns

    assert main(["sweep", "--resume", "--out", str(sweep), "--executor", "ray", "--quiet"]) == 0
    assert "1 finished before (skipped), 1 to run" in capsys.readouterr().out
    assert not marker.exists(), "a pickle from the sweep directory was loaded"
    assert _listing(sweep / "ray") == planted  # Tune neither read nor wrote there
    assert (sweep / "runs" / "c000_s00" / "trial.json").stat().st_mtime_ns == kept
    rows = read_rows(sweep)
    assert [r["run"] for r in rows] == ["runs/c000_s00", "runs/c001_s00"]
    assert [r["executor"] for r in rows] == ["local", "ray"]


# ----------------------------------------------------------------------------- records as paths


def _refused(sweep, capsys, fragment):
    before = {p: p.read_bytes() for p in sweep.rglob("*") if p.is_file() and not p.is_symlink()}
    assert main(["sweep", "--resume", "--out", str(sweep), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1, err
    assert fragment in err, err
    after = {p: p.read_bytes() for p in sweep.rglob("*") if p.is_file() and not p.is_symlink()}
    assert after == before  # nothing written, nothing lost
    return err


@pytest.mark.parametrize("name", ["../../outside", "/tmp/outside", "c000_s00/../../x", "", 7])
def test_a_run_record_naming_another_path_is_refused(sweep, capsys, name):
    record = sweep / "runs" / "c000_s00" / "trial.json"
    data = json.loads(record.read_text())
    data["name"] = name
    record.write_text(json.dumps(data))
    err = _refused(sweep, capsys, "names run")
    assert "cNNN_sNN" in err


def test_a_run_record_that_is_not_a_json_object_is_refused(sweep, capsys):
    (sweep / "runs" / "c000_s00" / "trial.json").write_text("[1, 2]")
    _refused(sweep, capsys, "is not a sweep run record")


def test_a_run_directory_that_is_a_symlink_is_refused(sweep, tmp_path, capsys):
    elsewhere = tmp_path / "elsewhere"
    shutil.move(sweep / "runs" / "c001_s00", elsewhere)
    os.symlink(elsewhere, sweep / "runs" / "c001_s00")
    _refused(sweep, capsys, "is a symbolic link")


def test_a_runs_folder_that_is_a_symlink_is_refused(sweep, tmp_path, capsys):
    elsewhere = tmp_path / "elsewhere"
    shutil.move(sweep / "runs", elsewhere)
    os.symlink(elsewhere, sweep / "runs")
    _refused(sweep, capsys, "is a symbolic link")


def test_a_record_file_linked_out_of_the_sweep_is_refused(sweep, tmp_path, capsys):
    summary = sweep / "runs" / "c000_s00" / "eval" / "summary.json"
    outside = tmp_path / "summary.json"
    shutil.move(summary, outside)
    os.symlink(outside, summary)
    _refused(sweep, capsys, "is a symbolic link")


@pytest.mark.parametrize(
    "name", ["../x", "/tmp/x", "c000_s00/../../x", "c0_s0", "c\u0660\u0660\u0660_s00"]
)
def test_run_names_outside_the_pattern_are_refused(tmp_path, name):
    with pytest.raises(CrestrlError, match="is not the name of a sweep run"):
        run_path(tmp_path, name)
