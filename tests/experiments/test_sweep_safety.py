"""A sweep directory handed over by someone else: nothing in it is unpickled (Ray Tune's state
included)."""

import csv
import pickle
import shutil

import pytest

from crestrl.cli import main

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
