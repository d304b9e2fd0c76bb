"""Cases run together as worlds of one batched world give, case by case, the episodes and rows
of each case run alone: same starts, same per-episode random streams, same fields."""

from __future__ import annotations

import numpy as np
import pytest

from crestrl.agents.ddpg import DDPG
from crestrl.config import load_config
from crestrl.envs import task
from crestrl.policies.learned import LearnedPolicy
from crestrl.policies.rules import RandomPolicy
from crestrl.reproduce import cases
from crestrl.reproduce.cases import (
    CaseSpec,
    episode_rows,
    leaderless_rows,
    remove_leaders,
    rule_factory,
    run_cases,
    run_episodes,
)
from crestrl.training.learners import agent_config


@pytest.mark.parametrize("scenario", ["leaders_followers", "leaders_followers_leader_c3a"])
def test_batched_cases_give_the_rows_of_each_case_run_alone(monkeypatch, scenario):
    # Two worlds per case for three episodes: every case refills a world mid-run.
    monkeypatch.setattr(cases, "CASE_BATCH", 2)
    cfg = load_config(scenario, ["episode.max_steps=15", "followers.count=5"])
    follower = next(g for g in task.feature_groups(cfg) if g.name == "follower")
    agent = DDPG(follower.dim, agent_config(cfg, "follower"), seed=4)  # untrained, deterministic

    def learned(world):
        return LearnedPolicy(cfg, {"follower": agent})

    factories = [learned, rule_factory, lambda world: RandomPolicy()]
    specs = [
        CaseSpec(f, 3, seed, edit_start=edit)
        for f, seed in zip(factories, (7, 7, 8), strict=True)
        for edit in (None, remove_leaders)
    ]
    together = run_cases(cfg, specs, "together")
    assert len(together) == len(specs)
    for spec, res in zip(specs, together, strict=True):
        alone = run_episodes(cfg, spec.factory, 3, spec.seed, "alone", edit_start=spec.edit_start)
        rows = leaderless_rows if spec.edit_start else episode_rows
        np.testing.assert_equal(rows(res, cfg), rows(alone, cfg))
        for a, b in zip(res.episodes, alone.episodes, strict=True):
            assert a.arrival_steps == b.arrival_steps and a.steps == b.steps
            assert a.trajectory is not None and b.trajectory is not None
            np.testing.assert_array_equal(a.trajectory.positions, b.trajectory.positions)
    # The cases differ from one another: the comparison above could fail.
    moved = [res.episodes[0].trajectory.positions[-1] for res in together[::2]]
    assert not np.array_equal(moved[0], moved[1]) and not np.array_equal(moved[1], moved[2])
