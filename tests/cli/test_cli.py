"""The CLI end to end: every bundled scenario, the summary contract, errors, determinism."""

import json
import subprocess
import sys

import numpy as np
import pytest

from crestrl.cli import main
from crestrl.config import bundled_scenarios
from crestrl.io.trajectory import load_npz


def _run(*args):
    return subprocess.run(
        [sys.executable, "-m", "crestrl", *args], capture_output=True, text=True, timeout=300
    )


@pytest.mark.parametrize("scenario", bundled_scenarios())
def test_simulate_every_bundled_scenario(tmp_path, scenario):
    out = tmp_path / "run"
    code = main(
        [
            "simulate",
            scenario,
            "--episodes",
            "2",
            "--seed",
            "3",
            "--out",
            str(out),
            "--save-trajectories",
            "1",
            "--set",
            "episode.max_steps=60",
            "--quiet",
        ]
    )
    assert code == 0
    summary = json.loads((out / "summary.json").read_text())
    for key in ("episodes", "seed", "arrival_steps", "mean_arrival_steps", "arrived_fraction"):
        assert key in summary
    assert summary["episodes"] == 2 and summary["seed"] == 3
    n_cells = len(summary["arrival_steps"][0])
    assert all(len(e) == n_cells for e in summary["arrival_steps"])
    assert 0.0 <= summary["arrived_fraction"] <= 1.0
    assert "seed = 3" in (out / "config.toml").read_text()
    assert (out / "arrivals.csv").read_text().count("\n") == 1 + 2 * n_cells
    traj = load_npz(out / "trajectories" / "episode_0000.npz")
    assert traj.positions.shape[1] >= n_cells + 1
    assert (out / "trajectories" / "episode_0000.extxyz").stat().st_size > 0


def test_same_seed_same_summary(tmp_path):
    args = ["simulate", "single_leader", "--episodes", "20", "--quiet"]
    assert main([*args, "--seed", "9", "--out", str(tmp_path / "a")]) == 0
    assert main([*args, "--seed", "9", "--out", str(tmp_path / "b")]) == 0
    a = (tmp_path / "a" / "summary.json").read_bytes()
    b = (tmp_path / "b" / "summary.json").read_bytes()
    assert a == b
    assert main([*args, "--seed", "10", "--out", str(tmp_path / "c")]) == 0
    assert (tmp_path / "c" / "summary.json").read_bytes() != a


def test_random_policy_is_reproducible(tmp_path):
    args = [
        "simulate",
        "single_leader",
        "--policy",
        "random",
        "--episodes",
        "2",
        "--quiet",
        "--set",
        "episode.max_steps=200",
    ]
    main([*args, "--out", str(tmp_path / "a")])
    main([*args, "--out", str(tmp_path / "b")])
    a = json.loads((tmp_path / "a" / "summary.json").read_text())
    b = json.loads((tmp_path / "b" / "summary.json").read_text())
    assert a == b and a["policy"] == "random"


@pytest.mark.parametrize(
    ("args", "fragment"),
    [
        (["simulate", "single_leader", "--set", "physics.tau=-2"], "physics.tau"),
        (["simulate", "single_leader", "--set", "bogus"], "section.key=value"),
        (["simulate", "nowhere.toml"], "does not exist"),
        (["simulate", "single_leader", "--episodes", "0"], "at least 1"),
        (["simulate", "single_leader", "--policy", "ddpg"], "invalid choice"),
    ],
)
def test_bad_input_one_line_exit_2_nothing_written(tmp_path, args, fragment):
    out = tmp_path / "out"
    proc = _run(*args, "--out", str(out))
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    assert fragment in lines[0]
    assert "Traceback" not in proc.stderr
    assert not out.exists()
    assert list(tmp_path.iterdir()) == []


def test_malformed_config_file(tmp_path):
    cfg = tmp_path / "bad.toml"
    cfg.write_text("[leaders]\ncount = 'many'\n")
    proc = _run("simulate", str(cfg), "--out", str(tmp_path / "out"))
    assert proc.returncode == 2
    assert proc.stderr.count("\n") == 1 and "leaders.count" in proc.stderr
    assert not (tmp_path / "out").exists()


def test_existing_output_is_not_overwritten(tmp_path):
    out = tmp_path / "run"
    out.mkdir()
    (out / "precious.txt").write_text("keep")
    code = main(["simulate", "single_leader", "--episodes", "1", "--out", str(out), "--quiet"])
    assert code == 2
    assert (out / "precious.txt").read_text() == "keep"
    assert sorted(p.name for p in out.iterdir()) == ["precious.txt"]
    code = main(
        ["simulate", "single_leader", "--episodes", "1", "--out", str(out), "--quiet", "--force"]
    )
    # not crestrl's: --force does not replace it either (tests/cli/test_cli_safety.py)
    assert code == 2 and (out / "precious.txt").read_text() == "keep"
    (out / "run.json").write_text('{"environment": {"crestrl": "0"}}')  # an older crestrl run
    code = main(
        ["simulate", "single_leader", "--episodes", "1", "--out", str(out), "--quiet", "--force"]
    )
    assert code == 0 and not (out / "precious.txt").exists()


def test_help_documents_every_option():
    proc = _run("simulate", "--help")
    assert proc.returncode == 0
    for opt in ("--policy", "--episodes", "--seed", "--out", "--save-trajectories", "--set"):
        assert opt in proc.stdout


def test_trajectory_matches_summary(tmp_path):
    out = tmp_path / "run"
    main(
        [
            "simulate",
            "single_leader",
            "--episodes",
            "1",
            "--out",
            str(out),
            "--quiet",
            "--save-trajectories",
            "1",
        ]
    )
    summary = json.loads((out / "summary.json").read_text())
    traj = load_npz(out / "trajectories" / "episode_0000.npz")
    assert traj.positions.shape[0] == summary["arrival_steps"][0][0] + 1
    assert np.all(traj.positions[0, 1] == [5.0, 5.0])


TINY_TRAIN = [
    "--set",
    "train.total_env_steps=20000",
    "--set",
    "train.n_worlds=8",
    "--set",
    "train.action_repeat=5",
    "--set",
    "train.episode_max_steps=200",
    "--set",
    "leader_agent.action=direction",
    "--set",
    "leader_agent.memory_size=20000",
    "--set",
    "leader_agent.learning_starts=500",
    "--set",
    "train.log_every=5000",
    "--set",
    "train.checkpoint_every=20",
]


def test_train_and_evaluate_end_to_end(tmp_path):
    run = tmp_path / "run"
    assert main(["train", "single_leader", "--out", str(run), "--quiet", *TINY_TRAIN]) == 0
    for name in ("config.toml", "run.json", "progress.csv", "episodes.csv"):
        assert (run / name).is_file(), name
    env = json.loads((run / "run.json").read_text())["environment"]
    assert env["cpu"] and env["cpu_target"]  # training is bit-exact only on the same CPU type
    assert (run / "final" / "leader.pt").is_file()
    assert (run / "checkpoint" / "state.json").is_file()
    assert any((run / "tb").iterdir())
    header = (run / "progress.csv").read_text().splitlines()[0].split(",")
    for key in (
        "charts/episodic_return",
        "losses/critic",
        "values/q_mean",
        "charts/steps_per_second",
    ):
        assert key in header
    code = main(["evaluate", str(run), "--episodes", "12", "--seed", "5", "--quiet"])
    assert code == 0
    summary = json.loads((run / "eval" / "summary.json").read_text())
    for key in (
        "direction_error_deg",
        "arrival_steps",
        "baseline_arrival_steps",
        "mean_arrival_steps",
        "baseline_mean_arrival_steps",
        "mannwhitney_p",
        "arrived_fraction",
    ):
        assert key in summary, key
    assert len(summary["arrival_steps"]) == 12
    assert 0.0 <= summary["direction_error_deg"] <= 180.0
    assert (run / "eval" / "fig4_directions.png").stat().st_size > 1000
    assert (run / "eval" / "figS1_arrival_steps.png").stat().st_size > 1000
    # the baseline is the agent-based model on the same starts as `crestrl simulate`
    sim = tmp_path / "sim"
    main(
        [
            "simulate",
            "single_leader",
            "--episodes",
            "12",
            "--seed",
            "5",
            "--out",
            str(sim),
            "--quiet",
        ]
    )
    ref = json.loads((sim / "summary.json").read_text())
    assert summary["baseline_arrival_steps"] == [e[0] for e in ref["arrival_steps"]]


def test_train_usage_errors(tmp_path):
    proc = _run("train", "--resume", str(tmp_path / "nothing"))
    assert proc.returncode == 2 and "not a run directory" in proc.stderr
    proc = _run("train", "single_leader")
    assert proc.returncode == 2 and "--out" in proc.stderr
    proc = _run("evaluate", str(tmp_path))
    assert proc.returncode == 2 and "not a run directory" in proc.stderr


def test_demo_end_to_end_on_a_tiny_budget(tmp_path, capsys):
    from crestrl.commands.runs import run_trajectory_files

    out = tmp_path / "demo"
    args = ["demo", "--out", str(out), "--episodes", "5", "--train-steps", "20000"]
    args += ["--eval-episodes", "4", "--quiet"]
    assert main(args) == 0
    assert (out / "demo.png").stat().st_size > 1000
    assert (out / "single_leader" / "final" / "leader.pt").is_file()
    summary = json.loads((out / "single_leader" / "eval" / "summary.json").read_text())
    assert len(summary["arrival_steps"]) == 4
    assert (out / "single_leader" / "eval" / "figS1_arrival_steps.png").is_file()
    assert not list(tmp_path.glob(".demo.staging*"))
    # Trajectories lie where `crestrl render DIR` looks, each beside the config it ran with.
    assert list(run_trajectory_files(out)) == [0]
    for name in ("leaders_cil", "leaders_coa"):
        assert list(run_trajectory_files(out / name)) == [0]
        assert f'name = "{name}"' in (out / name / "config.toml").read_text()
    # Every path the demo prints exists once it has finished (none inside its staging folder).
    printed = capsys.readouterr().out
    assert ".staging" not in printed
    named = [w.strip(",;") for w in printed.split() if str(tmp_path) in w]
    assert len(named) >= 8
    for word in named:
        assert (tmp_path / word.split(str(tmp_path) + "/")[1]).exists(), word
    # A second demo into the same folder is refused without --force and replaces it with it.
    first = (out / "summary.json").read_bytes()
    assert main(args) == 2
    assert main([*args, "--force"]) == 0
    assert (out / "summary.json").read_bytes() == first
    assert not list(tmp_path.glob(".demo.*"))


def test_python_m_crestrl_runs_the_command_only_as_the_main_module(monkeypatch):
    # The local executor's spawned workers import the main module again as __mp_main__;
    # that import must not run the command line a second time.
    import runpy

    import crestrl.cli

    calls: list[int] = []
    monkeypatch.setattr(crestrl.cli, "main", lambda *a, **k: calls.append(1) or 0)
    runpy.run_module("crestrl", run_name="__mp_main__")
    assert calls == []
    with pytest.raises(SystemExit) as exc:
        runpy.run_module("crestrl", run_name="__main__")
    assert exc.value.code == 0 and calls == [1]
