"""The training loop: transitions, determinism, resume after a kill, and learning."""

import json
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
import torch

from crestrl.config import load_config
from crestrl.experiments.evaluate import direction_errors
from crestrl.training.trainer import Trainer

FAST = [
    "leader_agent.action=direction",
    "leader_agent.gamma=0.99",
    "leader_agent.critic_lr=1e-3",
    "leader_agent.target_rate=0.005",
    "leader_agent.memory_size=200000",
    "leader_agent.learning_starts=2000",
    "leader_agent.batch_size=128",
    "leader_agent.updates_per_step=2",
    "leader_agent.noise=gaussian_angle",
    "train.n_worlds=16",
    "train.action_repeat=10",
    "train.episode_max_steps=400",
    "train.log_every=20000",
]


def _trainer(tmp_path, *sets):
    cfg = load_config("single_leader", [*FAST, *sets])
    d = tmp_path / "run"
    d.mkdir(parents=True, exist_ok=True)
    return Trainer(cfg, d)


def _weights(trainer):
    return [p.detach().clone() for p in trainer.agents["leader"].actor.parameters()]


def test_discounts_zero_on_arrival_and_bootstrap_on_truncation(tmp_path):
    t = _trainer(
        tmp_path,
        "train.episode_max_steps=20",
        "train.action_repeat=3",
        "leader_agent.gamma=0.9",
        "train.total_env_steps=16000",
        "leader_agent.learning_starts=100000",
        "leader_agent.memory_size=100000",
        "start.layout=region",
        "start.region=[4.5, 5.5, 5.3, 6.1]",  # just above the placode: many arrive in 20 steps
    )
    t.run()
    rb = t.agents["leader"].replay
    disc = np.round(rb.state_dict()["discount"][: len(rb)].astype(float), 6)
    values = set(disc.tolist())
    # decisions of 3 steps bootstrap with 0.9^3; the last one, cut at the 20-step cap after 2
    # steps, with 0.9^2 (truncation bootstraps); a decision that arrives stores 0
    assert values <= {0.0, 0.729, 0.81}
    assert {0.729, 0.81} <= values
    assert 0.0 in values
    assert t.c.episodes >= 16 * (16000 // 16 // 20)  # every episode ends within the cap


@pytest.mark.parametrize("backend", ["torch", "numba"])
def test_same_seed_same_weights(tmp_path, backend):
    sets = ["train.total_env_steps=40000", f"leader_agent.backend={backend}"]
    runs = []
    for k in range(2):
        t = _trainer(tmp_path / str(k), *sets, "seed=3")
        t.run()
        assert t.agents["leader"].updates > 50
        runs.append(_weights(t))
    for a, b in zip(*runs, strict=True):
        assert torch.equal(a, b)
    other = _trainer(tmp_path / "o", *sets, "seed=4")
    other.run()
    assert not all(torch.equal(a, b) for a, b in zip(runs[0], _weights(other), strict=True))


@pytest.mark.parametrize("backend", ["torch", "numba"])
def test_restore_from_a_checkpoint_continues_exactly(tmp_path, backend):
    # In-process twin of the kill test below, for both backends: a run stopped at 20,000 env
    # steps and continued from its checkpoint to 40,000 ends where a 40,000-step run ends.
    sets = [
        f"leader_agent.backend={backend}",
        "train.finetune_fraction=0",  # the schedule would depend on the budget
        "train.eval_every=0",
        "seed=5",
    ]
    full = _trainer(tmp_path / "full", *sets, "train.total_env_steps=40000")
    full.run()
    half = _trainer(tmp_path / "half", *sets, "train.total_env_steps=20000")
    half.run()
    rest = Trainer(
        load_config("single_leader", [*FAST, *sets, "train.total_env_steps=40000"]), half.run_dir
    )
    rest.restore()
    assert rest.c.env_steps == 20000
    rest.run()
    assert rest.c.env_steps == full.c.env_steps == 40000
    assert rest.agents["leader"].updates == full.agents["leader"].updates
    for a, b in zip(_weights(full), _weights(rest), strict=True):
        assert torch.equal(a, b)
    a_state = full.agents["leader"].state_dict(include_replay=False)
    b_state = rest.agents["leader"].state_dict(include_replay=False)
    for k, v in a_state["critic_opt"]["state"].items():
        assert torch.equal(v["exp_avg_sq"], b_state["critic_opt"]["state"][k]["exp_avg_sq"])
    episodes = "episodes.csv"
    assert (full.run_dir / episodes).read_text() == (half.run_dir / episodes).read_text()


def _cli(*args):
    return [sys.executable, "-m", "crestrl", *args]


def test_resume_after_kill_continues_exactly(tmp_path):
    sets = [
        *FAST,
        "train.total_env_steps=400000",
        "train.checkpoint_every=100",
        "train.log_every=10000",
    ]
    flags = [x for s in sets for x in ("--set", s)]
    full = tmp_path / "full"
    subprocess.run(
        _cli("train", "single_leader", "--out", str(full), "--quiet", *flags),
        check=True,
        capture_output=True,
        timeout=600,
    )
    killed = tmp_path / "killed"
    proc = subprocess.Popen(
        _cli("train", "single_leader", "--out", str(killed), "--quiet", *flags),
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    state = killed / "checkpoint" / "state.json"
    deadline = time.time() + 300
    while time.time() < deadline:
        if state.exists() and json.loads(state.read_text())["episodes"] >= 300:
            break
        time.sleep(0.2)
    time.sleep(0.5)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert not (killed / "final").exists()
    if not state.exists():  # killed between the two renames of a checkpoint
        state = killed / "checkpoint.prev" / "state.json"
    at_kill = json.loads(state.read_text())
    assert 0 < at_kill["env_steps"] < 400000
    out = subprocess.run(
        _cli("train", "--resume", str(killed), "--quiet"),
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert out.returncode == 0, out.stderr
    assert "resuming" in out.stdout
    a = json.loads((full / "final" / "training.json").read_text())
    b = json.loads((killed / "final" / "training.json").read_text())
    assert a["env_steps"] == b["env_steps"] == 400000
    assert a["episodes"] == b["episodes"]
    assert a["updates"] == b["updates"]
    # no lost or duplicated episodes: the episode log is identical row for row
    assert (full / "episodes.csv").read_text() == (killed / "episodes.csv").read_text()
    wa = torch.load(full / "final" / "leader.pt", weights_only=True)["actor"]
    wb = torch.load(killed / "final" / "leader.pt", weights_only=True)["actor"]
    for k in wa:
        assert torch.equal(wa[k], wb[k]), k


def test_refuses_existing_run_without_resume_or_force(tmp_path):
    run = tmp_path / "run"
    run.mkdir()
    (run / "keep.txt").write_text("x")
    out = subprocess.run(
        _cli("train", "single_leader", "--out", str(run)), capture_output=True, text=True
    )
    assert out.returncode == 2 and "--force" in out.stderr
    assert (run / "keep.txt").exists()


@pytest.mark.parametrize("backend", ["torch", "numba"])
def test_learns_the_single_leader_task_on_a_small_budget(tmp_path, backend):
    """The bundled settings, 2 M env steps (a sixth of the full budget): the learned directions
    must already be close to the gradient (full runs: ~5 degrees at 2 M, 4-5 at 12 M)."""
    sets = ["seed=11", "train.total_env_steps=2000000", "train.eval_every=0"]
    cfg = load_config("single_leader", [*sets, f"leader_agent.backend={backend}"])
    run = tmp_path / "run"
    run.mkdir()
    t = Trainer(cfg, run)
    before = direction_errors(cfg, t.agents["leader"], target=True)["direction_error_deg"]
    t.run()
    after = direction_errors(cfg, t.agents["leader"], target=True)
    assert before > 45.0
    assert after["direction_error_deg"] < 15.0, after
    assert after["direction_error_interior_deg"] < 10.0, after


def test_a_world_that_blows_up_stops_training_with_an_error(tmp_path):
    """Training runs the same state check as simulate: a cell thrown out of the box (how an
    unstable integration first shows, before it overflows) ends it in one error."""
    from crestrl.errors import CrestrlError

    t = _trainer(tmp_path, "train.total_env_steps=4000", "leader_agent.learning_starts=100000")
    for _ in range(3):
        t.step()
    t.env.world.positions[2, 0] = 1e6
    with pytest.raises(CrestrlError, match=r"episode \d+ blew up at step \d+: .*physics\.dt"):
        t.step()


def test_the_training_env_holds_decisions_by_train_action_repeat_only():
    """env.action_repeat is the Gymnasium envs' hold; training uses train.action_repeat alone."""
    from crestrl.training.collector import train_config_for_env

    cfg = load_config("single_leader", ["env.action_repeat=3", "train.action_repeat=10"])
    env_cfg = train_config_for_env(cfg)
    assert env_cfg.env.action_repeat == 1 and env_cfg.train.action_repeat == 10
    assert env_cfg.env.action == "direction"
