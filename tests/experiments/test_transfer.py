"""Starting from a previous run (widened inputs) and training one cell type at a time (3.3)."""

import numpy as np
import pytest
import torch

from crestrl.agents.ddpg import DDPG
from crestrl.config import load_config
from crestrl.envs import task
from crestrl.errors import CrestrlError
from crestrl.experiments.metadata import write_run_metadata
from crestrl.training.learners import widen_inputs
from crestrl.training.trainer import Trainer

SMALL = [
    "train.n_worlds=2",
    "train.action_repeat=5",
    "train.episode_max_steps=60",
    "train.total_env_steps=400",
    "train.log_every=100000",
    "leader_agent.learning_starts=50",
    "leader_agent.batch_size=16",
    "follower_agent.learning_starts=50",
    "follower_agent.batch_size=16",
]


def _finished_single_leader(tmp_path):
    cfg = load_config(
        "single_leader", ["train.total_env_steps=200", "train.n_worlds=2", "train.eval_every=0"]
    )
    run = tmp_path / "sl"
    run.mkdir()
    write_run_metadata(run, cfg)
    t = Trainer(cfg, run)
    t.run()
    return run, t.agents["leader"]


def test_widened_network_acts_as_before_until_it_learns(tmp_path):
    run, old = _finished_single_leader(tmp_path)
    cfg = load_config("leaders_coa", [*SMALL, f"train.init_from={str(run)!r}"])
    d = tmp_path / "coa"
    d.mkdir()
    t = Trainer(cfg, d)
    new = t.agents["leader"]
    (g,) = task.feature_groups(cfg)
    assert g.features == ("position", "sdf1", "c3a") and new.obs_dim == 6
    rng = np.random.default_rng(0)
    obs4 = rng.uniform(-0.5, 0.5, (50, 4)).astype(np.float32)
    c3a = rng.normal(size=(50, 2)).astype(np.float32)
    obs6 = np.concatenate([obs4, c3a], axis=1)
    np.testing.assert_allclose(new.policy_directions(obs6), old.policy_directions(obs4), atol=1e-6)
    np.testing.assert_allclose(
        new.policy_directions(obs6, target=True),
        old.policy_directions(obs4, target=True),
        atol=1e-6,
    )
    # the critic too: Q(s, a) is unchanged by the added zero-weight inputs
    a = torch.tensor(rng.normal(size=(50, 2)), dtype=torch.float32)
    with torch.no_grad():
        q_old = old.critic(torch.from_numpy(obs4), a)
        q_new = new.critic(torch.from_numpy(obs6), a)
    np.testing.assert_allclose(q_new.numpy(), q_old.numpy(), rtol=1e-5, atol=1e-6)


def test_widen_inputs_refuses_to_drop_a_feature():
    agent = DDPG(6, load_config("leaders_coa").leader_agent, seed=0)
    state = agent.actor.state_dict()
    with pytest.raises(CrestrlError, match="lacks"):
        widen_inputs(state, ("position", "sdf1", "c3a"), ("position", "c3a"), 4)
    same = widen_inputs(state, ("position", "c3a"), ("position", "c3a"), 4)
    assert same is state


def test_frozen_type_stores_nothing_and_rule_driven_type_is_not_exported(tmp_path):
    cfg = load_config(
        "leaders_followers",
        [
            *SMALL,
            "leaders.count=2",
            "followers.count=3",
            "placodes.count=20",
            'train.learn=["follower"]',
        ],
    )
    d = tmp_path / "lf"
    d.mkdir()
    write_run_metadata(d, cfg)
    t = Trainer(cfg, d)
    leader_before = [p.detach().clone() for p in t.agents["leader"].actor.parameters()]
    t.run()
    assert len(t.agents["leader"].replay) == 0 and t.agents["leader"].updates == 0
    assert len(t.agents["follower"].replay) > 0 and t.agents["follower"].updates > 0
    for a, b in zip(leader_before, t.agents["leader"].actor.parameters(), strict=True):
        assert torch.equal(a, b)
    exported = sorted(p.name for p in (d / "final").glob("*.pt"))
    assert exported == ["follower.pt"]  # the leaders followed the rule; nothing to export


def test_learn_must_name_a_present_type(tmp_path):
    cfg = load_config("single_leader", [*SMALL, 'train.learn=["follower"]'])
    d = tmp_path / "x"
    d.mkdir()
    with pytest.raises(CrestrlError, match=r"train\.learn"):
        Trainer(cfg, d)
