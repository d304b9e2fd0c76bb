"""Whose C3a each cell senses (c3a.leader_sources / c3a.follower_sources) and per-type starts."""

import numpy as np
import pytest

from crestrl.config import load_config
from crestrl.errors import ConfigError
from crestrl.fields import kernels as fk
from crestrl.world import MOVING, World

# Two leaders on the left, two followers on the right, all at rest.
STARTS = "start.positions=[[2.0, 5.0], [2.0, 6.0], [6.0, 5.0], [6.0, 6.0]]"


def _world(*sets: str) -> World:
    cfg = load_config(
        "leaders_followers",
        [
            "leaders.count=2",
            "followers.count=2",
            "start.layout=explicit",
            STARTS,
            "placodes.count=20",
            *sets,
        ],
    )
    w = World(cfg)
    w.reset()
    return w


def _field_of(world: World, sources: list[int], steps: int) -> np.ndarray:
    """Diffuse a field held at the given cells (at rest) for ``steps`` particle steps."""
    cfg = world.config
    table = world.grid.source_table(world.positions[0, : world.n_cells], 0.25)
    rows = table[sources]
    held = rows[rows >= 0].astype(np.int64)
    c = np.zeros(world.grid.shape)
    r = cfg.c3a.diffusivity * cfg.c3a.dt / cfg.grid.spacing**2
    for _ in range(steps):
        fk.diffuse(c, held, 1.0, r, 0.0, False, cfg.c3a_substeps)
    return c


def _still(world: World, steps: int) -> None:
    for _ in range(steps):
        world.step(np.zeros((1, world.n_cells, 2)))


def test_paper_rule_followers_and_leaders_sense_all_other_cells():
    w = _world()
    _still(w, 15)
    assert w.c3a_others is not None and w.c3a_others.shape[1] == 4
    assert w.c3a_leaders is None
    np.testing.assert_array_equal(w.c3a_others[0, 2], _field_of(w, [0, 1, 3], 15))
    np.testing.assert_array_equal(w.c3a_others[0, 0], _field_of(w, [1, 2, 3], 15))


def test_followers_sensing_leader_c3a_read_one_leader_made_field():
    w = _world("c3a.follower_sources=leaders")
    _still(w, 15)
    assert w.c3a_others is not None and w.c3a_others.shape[1] == 2  # leaders only
    assert w.c3a_leaders is not None
    np.testing.assert_array_equal(w.c3a_leaders[0], _field_of(w, [0, 1], 15))
    # leaders still sense every other cell
    np.testing.assert_array_equal(w.c3a_others[0, 0], _field_of(w, [1, 2, 3], 15))
    s = w.sense()
    g = fk.gradient_at(w.c3a_leaders[0], w.positions[0, 2:4].copy(), 0.1, False)
    norm = np.hypot(g[:, 0], g[:, 1])
    np.testing.assert_allclose(s.c3a[0, 2:4], g / norm[:, None])
    assert np.all(s.c3a[0, 2:4, 0] < 0)  # the leaders are to the left


def test_leaders_sensing_only_leaders_ignore_followers():
    w = _world("c3a.leader_sources=leaders")
    _still(w, 15)
    assert w.c3a_others is not None
    np.testing.assert_array_equal(w.c3a_others[0, 0], _field_of(w, [1], 15))
    np.testing.assert_array_equal(w.c3a_others[0, 2], _field_of(w, [0, 1, 3], 15))


def test_a_follower_without_leaders_senses_nothing_under_leader_sourcing():
    cfg = load_config(
        "leaders_followers",
        [
            "leaders.count=0",
            "followers.count=2",
            "arrival.required=all",
            "start.layout=explicit",
            "start.positions=[[2.0, 5.0], [4.0, 5.0]]",
            "c3a.follower_sources=leaders",
        ],
    )
    w = World(cfg)
    w.reset()
    _still(w, 10)
    assert np.all(w.sense().c3a == 0.0)


def test_fields_of_arrived_cells_are_frozen_and_the_others_unchanged():
    """Skipping arrived cells' own fields leaves every moving cell's field as before."""
    cfg = load_config("leaders_coa", ["leaders.count=4", "arrival.rule=stay"])
    w = World(cfg)
    rng = np.random.default_rng(3)
    w.reset([rng])
    policy_dirs = lambda s: s.sdf1  # noqa: E731
    frozen: dict[int, np.ndarray] = {}
    for _ in range(400):
        w.step(policy_dirs(w.sense()))
        assert w.c3a_others is not None
        for i in range(4):
            if w.states[0, i] != MOVING:
                frozen.setdefault(i, w.c3a_others[0, i].copy())
                np.testing.assert_array_equal(w.c3a_others[0, i], frozen[i])
        if w.ended[0]:
            break
    assert frozen, "no cell arrived in this test episode"


def test_per_type_start_regions():
    cfg = load_config(
        "leaders_followers",
        ["start.leader_region=[2.5, 7.5, 2.5, 3.5]", "start.follower_region=[2.5, 7.5, 0.5, 2.5]"],
    )
    w = World(cfg)
    w.reset([np.random.default_rng(k) for k in range(1)])
    p = w.positions[0]
    assert np.all(p[:5, 1] >= 2.75) and np.all(p[5:20, 1] <= 2.25)


def test_leader_sourcing_needs_per_cell_fields():
    with pytest.raises(ConfigError, match="leader_sources"):
        load_config("leaders_followers", ["c3a.leader_sources=leaders", "c3a.sensing=ring"])


@pytest.mark.parametrize("sets", [(), ("c3a.follower_sources=leaders",)])
def test_skipping_the_shared_field_changes_no_cell(sets: tuple[str, ...]) -> None:
    """keep_shared_c3a = False (evaluation without C3a frames) moves every cell and every
    field a cell senses bit for bit as before, and leaves the shared field alone."""
    rng = np.random.default_rng(5)
    moves = rng.normal(size=(12, 1, 4, 2))
    a, b = _world(*sets), _world(*sets)
    b.keep_shared_c3a = False
    for d in moves:
        a.step(d)
        b.step(d)
    np.testing.assert_array_equal(a.positions, b.positions)
    for name in ("c3a_others", "c3a_leaders"):
        fa, fb = getattr(a, name), getattr(b, name)
        assert (fa is None) == (fb is None)
        if fa is not None:
            np.testing.assert_array_equal(fa, fb)
    assert a.c3a is not None and a.c3a.any()
    assert b.c3a is not None and not b.c3a.any()


def test_a_world_sensing_the_shared_field_keeps_it() -> None:
    """Under c3a.sensing = "ring" the shared field is what cells sense: never skipped."""
    a, b = _world("c3a.sensing=ring"), _world("c3a.sensing=ring")
    b.keep_shared_c3a = False
    for _ in range(5):
        a.step(np.ones((1, 4, 2)))
        b.step(np.ones((1, 4, 2)))
    assert a.c3a is not None and b.c3a is not None and b.c3a.any()
    np.testing.assert_array_equal(a.c3a, b.c3a)
    np.testing.assert_array_equal(a.sense().c3a, b.sense().c3a)
