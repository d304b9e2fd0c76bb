"""``train.continue_from``: a run that goes on with another run's whole learners."""

from pathlib import Path

import numpy as np
import pytest
import torch

from crestrl.config import load_config
from crestrl.errors import CrestrlError
from crestrl.training.actors import export_actors, load_agents
from crestrl.training.trainer import Trainer

SMALL = [
    "leader_agent.memory_size=5000",
    "leader_agent.learning_starts=100",
    "leader_agent.batch_size=16",
    "leader_agent.hidden=[16, 16]",
    "leader_agent.sigma_decay_steps=2000",
    "train.n_worlds=4",
    "train.action_repeat=5",
    "train.episode_max_steps=100",
    "train.log_every=400",
    "train.checkpoint_every=1000",
    "train.eval_every=0",
    "train.finetune_fraction=0",
    "train.total_env_steps=600",
    "seed=3",
]


def _same(a, b) -> bool:
    """Whether two state trees (dicts, lists, tensors, arrays, numbers) are equal bit for bit."""
    if isinstance(a, dict):
        return a.keys() == b.keys() and all(_same(a[k], b[k]) for k in a)
    if isinstance(a, (list, tuple)):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b, strict=True))
    if isinstance(a, torch.Tensor):
        return torch.equal(a, b)
    if isinstance(a, np.ndarray):
        return np.array_equal(a, b)
    return a == b


def _train(path: Path, scenario: str, sets: list[str]) -> Trainer:
    path.mkdir()
    cfg = load_config(scenario, sets)
    (path / "config.toml").write_text(cfg.to_toml())  # as `crestrl train` writes it
    t = Trainer(cfg, path)
    t.run()
    return t


def test_a_continuation_starts_with_the_whole_learner_but_the_replay(tmp_path):
    first = _train(tmp_path / "a", "single_leader", SMALL)
    saved = load_agents(tmp_path / "a")["leader"]
    assert saved.updates > 0
    cfg = load_config("single_leader", [*SMALL, f"train.continue_from={str(tmp_path / 'a')!r}"])
    (tmp_path / "b").mkdir()
    t = Trainer(cfg, tmp_path / "b")
    agent = t.agents["leader"]
    # networks, targets, optimiser moments, the noise's generator and counters: all of them
    mine, theirs = agent.state_dict(include_replay=False), saved.state_dict(include_replay=False)
    assert _same(mine["noise"]["rng"], theirs["noise"]["rng"])
    # every world starts a new episode, so the noise processes start afresh (as at any start)
    assert _same({**mine, "noise": None}, {**theirs, "noise": None})
    assert len(agent.replay) == 0  # the memory refills here
    # the noise decays on from where the first run left it, not from the start
    before = first._noise_sigma("leader")
    assert t.collector.steps_before == saved.env_steps > 500
    t.run()
    assert t._noise_sigma("leader") < before < 0.5
    assert agent.updates > saved.updates

    # a start from the same run's networks only (init_from) decays from the start again
    cfg = load_config("single_leader", [*SMALL, f"train.init_from={str(tmp_path / 'a')!r}"])
    (tmp_path / "c").mkdir()
    fresh = Trainer(cfg, tmp_path / "c")
    fresh.run()
    assert fresh._noise_sigma("leader") == pytest.approx(before)  # the same 600 steps
    assert fresh.agents["leader"].updates < agent.updates


def test_a_continuation_is_refused_for_other_learners_or_actors_alone(tmp_path):
    _train(tmp_path / "a", "single_leader", SMALL)
    # leaders_cil's leaders see what the single leader saw; leaders_coa's also see C3a
    coa = [*SMALL, "leaders.count=2", "c3a.scheme=window", "train.total_env_steps=100"]
    cfg = load_config("leaders_coa", [*coa, f"train.continue_from={str(tmp_path / 'a')!r}"])
    (tmp_path / "b").mkdir()
    with pytest.raises(CrestrlError, match=r"observation .* differs"):
        Trainer(cfg, tmp_path / "b")
    export_actors(tmp_path / "a", tmp_path / "actors")
    cfg = load_config(
        "single_leader", [*SMALL, f"train.continue_from={str(tmp_path / 'actors')!r}"]
    )
    (tmp_path / "d").mkdir()
    with pytest.raises(CrestrlError, match="not a training run"):
        Trainer(cfg, tmp_path / "d")


def test_a_continuation_of_followers_needs_a_run_that_trained_them(tmp_path):
    lf = [
        "leaders.count=2",
        "followers.count=3",
        "train.n_worlds=2",
        "train.action_repeat=5",
        "train.episode_max_steps=60",
        "train.total_env_steps=100",
        "train.eval_every=0",
        "train.finetune_fraction=0",
        "leader_agent.hidden=[16, 16]",
        "follower_agent.hidden=[16, 16]",
    ]
    _train(tmp_path / "leaders", "leaders_followers", [*lf, 'train.learn=["leader"]'])
    sets = [*lf, 'train.learn=["follower"]', f"train.continue_from={str(tmp_path / 'leaders')!r}"]
    (tmp_path / "f").mkdir()
    with pytest.raises(CrestrlError, match="holds no follower learner"):
        Trainer(load_config("leaders_followers", sets), tmp_path / "f")
