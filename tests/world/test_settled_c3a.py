"""Settled C3a fields (``World.settle_c3a``): skipping their substeps changes no bit."""

import numpy as np

from crestrl.config import load_config
from crestrl.world import World

# Two leaders and two followers at rest, on a coarse grid with a fast decay, so that the
# fields settle (one substep leaves them bit for bit unchanged) within a few hundred steps.
SETS = [
    "leaders.count=2",
    "followers.count=2",
    "start.layout=explicit",
    "start.positions=[[2.0, 5.0], [2.0, 6.0], [6.0, 5.0], [6.0, 6.0]]",
    "grid.spacing=0.2",
    "c3a.decay=2.0",
]


def _pair() -> tuple[World, World]:
    cfg = load_config("leaders_followers", SETS)
    worlds = World(cfg), World(cfg)
    worlds[1].settle_c3a = False
    for w in worlds:
        w.reset()
    return worlds


def _step_both(worlds: tuple[World, World], directions: np.ndarray, steps: int) -> None:
    for _ in range(steps):
        for w in worlds:
            w.step(directions)
        on, off = worlds
        np.testing.assert_array_equal(on.positions, off.positions)
        np.testing.assert_array_equal(on.velocities, off.velocities)
        assert on.c3a_others is not None and off.c3a_others is not None
        np.testing.assert_array_equal(on.c3a_others, off.c3a_others)


def test_settled_fields_are_skipped_and_the_world_is_the_same_bit_for_bit():
    on, off = worlds = _pair()
    rest = np.zeros((1, on.n_cells, 2))
    _step_both(worlds, rest, 400)
    assert off.c3a_jobs_settled == 0
    settled, jobs = on.c3a_jobs_settled, on.c3a_jobs
    assert settled > 0 and jobs == off.c3a_jobs
    # Once settled, a field at rest stays settled: every job of the next step is.
    _step_both(worlds, rest, 1)
    assert on.c3a_jobs_settled - settled == on.c3a_jobs - jobs > 0
    # Cells that move hold other nodes: their fields are not settled until they settle again.
    push = np.tile([[0.0, 1.0]], (1, on.n_cells, 1))
    before, jobs = on.c3a_jobs_settled, on.c3a_jobs
    _step_both(worlds, push, 20)
    assert on.c3a_jobs_settled - before < on.c3a_jobs - jobs
    _step_both(worlds, rest, 400)
    assert on.c3a_jobs_settled > before
