"""crestrl sweep: grids refused before any work, runs and seeds, aggregation, resuming a killed
sweep, and (with the 'ray' extra) the same numbers from Ray Tune as from the local pool."""

import csv
import json
import os
import signal
import subprocess
import sys
import time

import pytest

from crestrl.cli import main
from crestrl.errors import ConfigError
from crestrl.experiments.sweep import METRICS, parse_grid, trial_seeds

# A budget small enough for seconds per run, large enough for some hundred updates, so that
# the learning rate and the seed change the numbers.
TINY = [
    "train.total_env_steps=1200",
    "train.n_worlds=4",
    "train.action_repeat=4",
    "episode.max_steps=120",
    "train.log_every=600",
    "train.checkpoint_every=2",
    "leader_agent.learning_starts=40",
    "leader_agent.memory_size=2000",
    "leader_agent.batch_size=32",
    "leader_agent.action=direction",
]
GRID = ["--grid", "leader_agent.actor_lr=1e-3,1e-2", "--grid", "leader_agent.gamma=0.9,0.99"]
COMMON = ["--seeds", "2", "--eval-episodes", "12", "--quiet"]


def _sets(extra=()):
    out = []
    for s in [*TINY, *extra]:
        out += ["--set", s]
    return out


def sweep_args(out, *extra, grid=GRID, sets=()):
    return ["sweep", "single_leader", *_sets(sets), *grid, *COMMON, "--out", str(out), *extra]


def read_rows(path):
    with open(path / "sweep.csv", newline="") as fh:
        return list(csv.DictReader(fh))


def metrics_by_run(rows, keys=("leader_agent.actor_lr", "leader_agent.gamma")):
    """{(swept values..., seed): (metrics...)}: what must not depend on the executor."""
    return {(*(float(r[k]) for k in keys), r["seed"]): tuple(r[m] for m in METRICS) for r in rows}


@pytest.fixture(scope="module")
def local_sweep(tmp_path_factory):
    out = tmp_path_factory.mktemp("sweep") / "local"
    assert main(sweep_args(out, "--jobs", "2")) == 0
    return out


# ----------------------------------------------------------------------------- the grid


@pytest.mark.parametrize(
    ("items", "fragment"),
    [
        (["leaders.w_local"], "expected SECTION.KEY=V1,V2"),
        (["leaders.w_local="], "lists no values"),
        (["leaders.w_local=,"], "lists no values"),
        (["seed=1,2"], "--seeds K"),
        (["train.n_worlds=1", "train.n_worlds=2"], "given twice"),
        (["train.n_worlds=2,2"], "more than once"),
        ([], "at least one --grid"),
    ],
)
def test_malformed_grids_are_refused(items, fragment):
    with pytest.raises(ConfigError, match=fragment):
        parse_grid(items)


def test_grid_values_may_be_lists_and_bare_words():
    (a, b) = parse_grid(["start.region=[4, 6, 4, 6],[0, 10, 0, 10]", "arrival.rule=stay,chain"])
    assert a.values == ("[4, 6, 4, 6]", "[0, 10, 0, 10]")
    assert b.values == ("stay", "chain")


def test_run_seeds_are_spawned_and_do_not_depend_on_their_count():
    assert trial_seeds(7, 3)[:2] == trial_seeds(7, 2)
    assert len(set(trial_seeds(7, 3))) == 3
    assert trial_seeds(7, 2) != trial_seeds(8, 2)


@pytest.mark.parametrize(
    ("grid", "fragment"),
    [
        (["--grid", "leaders.speed=1,2"], "unknown key leaders.speed"),
        (["--grid", "train.n_worlds=4,0"], "--grid train.n_worlds=0"),
        (["--grid", "train.n_worlds="], "lists no values"),
        # each value alone is valid, not together: w_local > 0 needs C3a
        (
            ["--grid", "leaders.w_local=0,0.5", "--grid", "c3a.enabled=true,false"],
            "combination leaders.w_local=0.5, c3a.enabled=false",
        ),
    ],
)
def test_bad_grids_are_refused_in_one_line_before_anything(tmp_path, capsys, grid, fragment):
    out = tmp_path / "sweep"
    assert main(sweep_args(out, grid=grid)) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1
    assert fragment in err
    assert not out.exists()
    assert os.listdir(tmp_path) == []


def test_ray_options_need_the_ray_executor(tmp_path, capsys):
    assert main(sweep_args(tmp_path / "s", "--address", "127.0.0.1:6379")) == 2
    assert "--executor ray" in capsys.readouterr().err


def test_executor_options_are_checked_before_dir(tmp_path, capsys):
    out = tmp_path / "s"
    out.mkdir()
    (out / "notes.txt").write_text("mine")
    assert main(sweep_args(out, "--address", "127.0.0.1:6379")) == 2
    assert "--executor ray" in capsys.readouterr().err
    assert os.listdir(out) == ["notes.txt"]


@pytest.mark.parametrize("jobs", [None, 3])
def test_the_executor_is_built_once(tmp_path, monkeypatch, jobs):
    """One executor per sweep; without --jobs the local pool is sized from the CPUs a run uses."""
    import crestrl.commands.runs as runs
    import crestrl.experiments.executors as executors
    from crestrl.experiments.sweep import plan_sweep

    built, ran = [], []
    real = executors.make_executor

    def make(*args, **kwargs):
        built.append(real(*args, **kwargs))
        return built[-1]

    def sweep_command(spec, out, executor, **kwargs):
        ran.append((spec, executor))
        return 0

    monkeypatch.setattr(executors, "make_executor", make)
    monkeypatch.setattr(executors, "available_cpus", lambda: 8)
    monkeypatch.setattr(runs, "sweep_command", sweep_command)
    extra = () if jobs is None else ("--jobs", str(jobs))
    assert main(sweep_args(tmp_path / "s", *extra)) == 0
    [(spec, executor)] = ran
    assert built == [executor]
    cpus = max(t.cpus for t in plan_sweep(spec))
    assert executor.jobs == (max(1, 8 // cpus) if jobs is None else jobs)


def test_executor_ray_without_ray_says_how_to_install(tmp_path, capsys, monkeypatch):
    monkeypatch.setitem(sys.modules, "ray", None)  # import ray now raises ImportError
    assert main(sweep_args(tmp_path / "s", "--executor", "ray")) == 2
    err = capsys.readouterr().err
    assert "pip install 'crestrl[ray]'" in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "s").exists()


# ----------------------------------------------------------------------------- a sweep


def test_every_combination_and_seed_is_a_run_directory(local_sweep):
    rows = read_rows(local_sweep)
    assert len(rows) == 8
    combos = {(r["leader_agent.actor_lr"], r["leader_agent.gamma"]) for r in rows}
    assert len(combos) == 4
    seeds = {r["seed"] for r in rows}
    assert seeds == {str(s) for s in trial_seeds(0, 2)}  # the same 2 seeds for every combination
    for r in rows:
        run = local_sweep / r["run"]
        config = (run / "config.toml").read_text()
        assert f"seed = {r['seed']}\n" in config
        assert f"gamma = {r['leader_agent.gamma']}\n" in config
        assert (run / "final" / "leader.pt").is_file()
        summary = json.loads((run / "eval" / "summary.json").read_text())
        assert str(summary["arrived_fraction"]) == r["arrived_fraction"]
        assert r["executor"] == "local" and r["node"].startswith("local:")
        assert int(r["train_env_steps"]) >= 1200
    # the learning rate and the seed change what was learned
    errors = {r["direction_error_deg"] for r in rows}
    assert len(errors) == 8
    md = (local_sweep / "sweep.md").read_text()
    assert md.count("\n| 0.") == 4  # one line per combination
    assert (local_sweep / "sweep.png").stat().st_size > 10_000


def test_rerunning_a_finished_sweep_runs_nothing(local_sweep, capsys):
    before = read_rows(local_sweep)
    assert main(sweep_args(local_sweep, "--jobs", "2")) == 0
    out = capsys.readouterr().out
    assert "8 finished before (skipped), 0 to run" in out
    assert read_rows(local_sweep) == before
    # --resume reads the sweep from DIR
    assert main(["sweep", "--resume", "--out", str(local_sweep), "--quiet"]) == 0
    assert "8 finished before (skipped), 0 to run" in capsys.readouterr().out


def test_another_sweep_into_the_same_directory_is_refused(local_sweep, capsys):
    grid = ["--grid", "leader_agent.actor_lr=1e-3,1e-4", "--grid", "leader_agent.gamma=0.9,0.99"]
    assert main(sweep_args(local_sweep, grid=grid)) == 2
    err = capsys.readouterr().err
    assert "holds another sweep" in err and "grid" in err


def test_a_killed_sweep_finishes_only_the_missing_runs(local_sweep, tmp_path, capsys):
    out = tmp_path / "killed"
    # the gamma = 0.9 half of the fixture's sweep, one run at a time
    grid = ["--grid", "leader_agent.actor_lr=1e-3,1e-2"]
    args = sweep_args(out, "--jobs", "1", grid=grid, sets=["leader_agent.gamma=0.9"])
    finished = _kill_after_first_run(args, out)
    assert 1 <= len(finished) < 4
    stamps = {n: (out / "runs" / n / "trial.json").stat().st_mtime_ns for n in finished}

    assert main(args) == 0
    printed = capsys.readouterr().out
    assert f"{len(finished)} finished before (skipped), {4 - len(finished)} to run" in printed
    assert f"{4 - len(finished)} runs done" in printed
    for n, stamp in stamps.items():  # finished runs were not run again
        assert (out / "runs" / n / "trial.json").stat().st_mtime_ns == stamp
    resumed = metrics_by_run(read_rows(out), keys=("leader_agent.actor_lr",))
    full = metrics_by_run(read_rows(local_sweep))
    assert len(resumed) == 4
    for (lr, seed), metrics in resumed.items():
        assert metrics == full[(lr, 0.9, seed)]  # as the uninterrupted runs, with 2 jobs


# ----------------------------------------------------------------------------- Ray


def _kill_after_first_run(args, out, also=lambda: ()):
    """Start ``crestrl ARGS`` in its own session, SIGKILL it (and its process group) once a
    run has finished, then the PIDs in ``also()``; returns the finished runs' names."""
    proc = subprocess.Popen(
        [sys.executable, "-m", "crestrl", *args],
        start_new_session=True,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    try:
        deadline = time.monotonic() + 300
        while not list(out.glob("runs/*/trial.json")):
            assert proc.poll() is None, "the sweep ended before it could be killed"
            assert time.monotonic() < deadline
            time.sleep(0.2)
    finally:
        os.killpg(proc.pid, signal.SIGKILL)  # the driver and its pool's workers
        proc.wait()
        for pid in also():
            try:
                os.kill(pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
    return sorted(p.parent.name for p in out.glob("runs/*/trial.json"))


@pytest.mark.ray
def test_ray_tune_gives_the_same_numbers_as_the_local_pool(
    local_sweep, tmp_path, ray_procs, capsys
):
    out = tmp_path / "ray"
    # killed midway, then run again: a fresh Tuner for the runs without a trial.json
    finished = _kill_after_first_run(sweep_args(out, "--executor", "ray"), out, ray_procs.pids)
    assert 1 <= len(finished) < 8
    assert main(sweep_args(out, "--executor", "ray")) == 0
    printed = capsys.readouterr().out
    assert f"{len(finished)} finished before (skipped), {8 - len(finished)} to run" in printed
    rows = read_rows(out)
    assert len(rows) == 8
    assert {r["executor"] for r in rows} == {"ray"}
    assert all(len(r["node"]) > 20 for r in rows)  # Ray node ids
    assert metrics_by_run(rows) == metrics_by_run(read_rows(local_sweep))
    assert not (out / "ray").exists()  # Tune's experiment is kept out of the sweep


@pytest.mark.ray
def test_ray_trials_run_on_both_nodes_of_a_cluster(tmp_path, ray_cluster):
    out = tmp_path / "cluster"
    grid = ["--grid", "leader_agent.actor_lr=1e-3,1e-2"]
    assert main(sweep_args(out, "--executor", "ray", grid=grid)) == 0
    rows = read_rows(out)
    assert len(rows) == 4
    assert {r["node"] for r in rows} == set(ray_cluster)
