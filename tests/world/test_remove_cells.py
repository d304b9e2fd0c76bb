"""World.remove_cells: a cell taken out before step 0 is gone from the dynamics."""

import numpy as np
import pytest

from crestrl.config import load_config
from crestrl.kinds import LEADER, REMOVED
from crestrl.seeding import episode_generators
from crestrl.world import World


def _world(n_worlds=2):
    cfg = load_config("leaders_followers", ["episode.max_steps=50"])
    world = World(cfg, n_worlds=n_worlds)
    world.reset([episode_generators(3, k)[0] for k in range(n_worlds)])
    return world


def test_removed_leaders_stay_put_never_arrive_and_others_still_move():
    world = _world()
    leaders = np.flatnonzero(world.kinds[: world.n_cells] == LEADER)
    start = world.positions.copy()
    world.remove_cells([0], leaders)
    for _ in range(20):
        sensing = world.sense()
        world.step(np.tile([0.0, 1.0], (world.n_worlds, world.n_cells, 1)), sensing)
    assert np.all(world.states[0, leaders] == REMOVED)
    assert np.array_equal(world.positions[0, leaders], start[0, leaders])
    assert np.all(world.arrival_step[0, leaders] == -1)
    followers = np.arange(len(leaders), world.n_cells)
    assert np.all(world.positions[0, followers, 1] > start[0, followers, 1])
    # the other world keeps its leaders
    assert np.all(world.positions[1, leaders, 1] > start[1, leaders, 1])


def test_removed_cells_secrete_no_c3a():
    world = _world(1)
    world.remove_cells([0], np.arange(world.n_cells))
    world.step(np.zeros((1, world.n_cells, 2)), world.sense())
    assert world.c3a is not None and float(np.abs(world.c3a).max()) == 0.0


def test_only_nc_cells_can_be_removed():
    world = _world(1)
    with pytest.raises(ValueError, match="NC cells"):
        world.remove_cells([0], [world.n_cells])
