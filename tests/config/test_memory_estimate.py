"""The memory estimate made from a config before any work bounds what the run allocates."""

import numpy as np
import pytest

from crestrl.config import available_memory, estimate_memory, load_config
from crestrl.world import World


def _field_bytes(world):
    arrays = [world.sdf1, world.c3a, world.c3a_others, world.c3a_leaders]
    arrays += [getattr(world, name, None) for name in ("_work", "_work_many")]
    return sum(a.nbytes for a in arrays if a is not None)


@pytest.mark.parametrize(
    ("scenario", "overrides"),
    [
        ("single_leader", []),
        ("leaders_coa", []),
        ("leaders_coa", ["c3a.sensing=ring"]),
        ("leaders_followers", []),
    ],
)
def test_field_estimate_bounds_the_world_and_is_not_loose(scenario, overrides):
    cfg = load_config(scenario, overrides)
    world = World(cfg, n_worlds=3)
    held = _field_bytes(world)
    estimate = estimate_memory(cfg, worlds=3)["fields"]
    assert held <= estimate <= 3 * held


def test_replay_estimate_bounds_the_replay_memory():
    from crestrl.agents.replay import ReplayBuffer

    cfg = load_config(
        "single_leader", ["leader_agent.memory_size=5000", "leader_agent.learning_starts=100"]
    )
    memory = ReplayBuffer(5000, 6, 2, np.random.default_rng(0))
    held = sum(getattr(memory, k).nbytes for k in ("obs", "act", "reward", "next_obs", "discount"))
    assert held <= estimate_memory(cfg, training=True)["replay memory"] <= 2 * held


def test_estimate_grows_with_what_the_run_keeps():
    cfg = load_config("single_leader")
    base = sum(estimate_memory(cfg).values())
    assert sum(estimate_memory(cfg, episodes=1000).values()) > base
    assert sum(estimate_memory(cfg, saved_trajectories=2).values()) > base
    assert "networks" in estimate_memory(cfg, training=True)
    bigger = load_config("single_leader", ["box.size=20"])
    assert estimate_memory(bigger)["fields"] > 3.5 * estimate_memory(cfg)["fields"]


def test_available_memory_is_known_here():
    free = available_memory()
    assert free is None or free > 0
