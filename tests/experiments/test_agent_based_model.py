"""The agent-based model reproduces the paper's 3.1 arrival statistics."""

import numpy as np

from crestrl.config import load_config
from crestrl.experiments import simulate
from crestrl.policies import GradientPolicy, RandomPolicy


def test_gradient_rule_single_leader_mean_arrival_matches_the_paper():
    cfg = load_config("single_leader")
    res = simulate(cfg, lambda w: GradientPolicy(w.w_local), 2000, seed=2024)
    steps = np.array([e[0] for e in res.arrival_steps], dtype=float)
    assert not np.isnan(steps).any()  # every episode arrives
    mean = steps.mean()
    # paper: 160.03 for the "theoretical solution";
    # docs/model/measured.md 2.16: 163.8 (10,000 starts)
    assert 150.0 <= mean <= 170.0, mean
    # a constant-speed straight path gives ~158; the gradient detour adds only a few steps
    assert 55.0 < steps.std() < 80.0


def test_random_policy_is_much_slower():
    cfg = load_config("single_leader", ["episode.max_steps=400"])
    res = simulate(cfg, lambda w: RandomPolicy(), 10, seed=1)
    summary = res.summary()
    grad = simulate(cfg, lambda w: GradientPolicy(w.w_local), 10, seed=1).summary()
    assert grad["arrived_fraction"] == 1.0
    assert summary["arrived_fraction"] < 0.5
