"""crestrl train --rollout-workers N: refused without Ray; with it, workers' transitions reach
the learner at the single-process ratio of updates to data, and --deterministic reproduces."""

import sys

import pytest
import torch

from crestrl.cli import main
from crestrl.config import load_config

TINY = [
    "train.total_env_steps=2400",
    "train.n_worlds=4",
    "train.action_repeat=4",
    "train.episode_max_steps=100",
    "train.log_every=800",
    "leader_agent.learning_starts=40",
    "leader_agent.memory_size=4000",
    "leader_agent.batch_size=32",
    "leader_agent.updates_per_step=1",
]


def _args(out, *extra):
    sets = [x for s in TINY for x in ("--set", s)]
    return ["train", "single_leader", *sets, "--out", str(out), "--quiet", *extra]


def test_rollout_workers_without_ray_say_how_to_install(tmp_path, capsys, monkeypatch):
    monkeypatch.setitem(sys.modules, "ray", None)
    assert main(_args(tmp_path / "run", "--rollout-workers", "2")) == 2
    err = capsys.readouterr().err
    assert "--rollout-workers needs Ray" in err and "pip install 'crestrl[ray]'" in err
    assert not (tmp_path / "run").exists()


@pytest.mark.parametrize("extra", [["--deterministic"], ["--address", "127.0.0.1:6379"]])
def test_rollout_options_need_rollout_workers(tmp_path, capsys, extra):
    assert main(_args(tmp_path / "run", *extra)) == 2
    assert "options of --rollout-workers" in capsys.readouterr().err


def _train(tmp_path, name, workers, seed=0):
    from crestrl.training.rollouts import train_distributed

    cfg = load_config("single_leader", [*TINY, f"seed={seed}"])
    run = tmp_path / name
    run.mkdir()
    return train_distributed(cfg, run, workers=workers, deterministic=True, chunk=25)


@pytest.mark.ray
def test_deterministic_rollouts_give_the_same_run(tmp_path, ray_env):
    from crestrl.experiments.executors import ray_session

    with ray_session(num_cpus=2):
        a = _train(tmp_path, "a", 2)
        b = _train(tmp_path, "b", 2)
        c = _train(tmp_path, "c", 2, seed=1)
    for t in (a, b, c):
        # 2 workers x 25 steps x 4 worlds per exchange; one round of one update per 16 steps
        assert t.c.env_steps == 2400
        assert t.c.rounds == 2400 // 16
        assert t.agents["leader"].updates > 100
    wa, wb, wc = (list(t.agents["leader"].actor.parameters()) for t in (a, b, c))
    assert all(torch.equal(x, y) for x, y in zip(wa, wb, strict=True))
    assert not all(torch.equal(x, y) for x, y in zip(wa, wc, strict=True))
    assert (tmp_path / "a" / "episodes.csv").read_text() == (
        tmp_path / "b" / "episodes.csv"
    ).read_text()
    assert (tmp_path / "a" / "final" / "leader.pt").is_file()
