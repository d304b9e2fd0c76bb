"""The world as a whole: terminal speed, walls, dense clusters, arrival, C3a sensing."""

import numpy as np
import pytest

from crestrl.config import load_config
from crestrl.policies import GradientPolicy
from crestrl.world import ARRIVED, MOVING, PLACODE, REMOVED, World


def _world(name="single_leader", *sets):
    return World(load_config(name, list(sets)))


def test_free_cell_reaches_terminal_speed_in_the_world():
    w = _world()
    w.reset(positions=np.array([[1.0, 1.0]]))
    for _ in range(40):
        w.step(np.array([[[1.0, 0.0]]]))
    speed = np.hypot(*w.velocities[0, 0])
    assert speed == pytest.approx(0.4 * 0.5 / 1.0, rel=0.01)
    assert w.positions[0, 0, 1] == pytest.approx(1.0, abs=1e-12)


def test_cell_pressed_against_a_wall_stays_inside():
    w = _world()
    w.reset(positions=np.array([[1.0, 3.0]]))
    xs, vs = [], []
    for _ in range(1000):
        w.step(np.array([[[-1.0, -1.0]]]))
        xs.append(w.positions[0, 0].copy())
        vs.append(np.hypot(*w.velocities[0, 0]))
    xs = np.array(xs)
    r = 0.25
    assert xs.min() > 0.0  # the centre never leaves the box
    assert xs.min() > r - 0.05  # penetration into the wall stays small
    # Eq. 2 jumps from 0 to B at contact, so a pressed cell chatters at the wall instead of
    # resting; the chatter (measured: up to 0.051) stays well below the terminal speed 0.2.
    assert max(vs[500:]) < 0.1
    assert np.abs(xs[500:] - r).max() < 0.02


def test_forty_cells_pushed_together_stay_stable():
    cfg = load_config(
        "leaders_cil",
        ["leaders.count=40", "placodes.positions=[[0.3, 9.7]]", "episode.max_steps=5000"],
    )
    w = World(cfg)
    w.reset(np.random.default_rng(3))
    centre = np.array([5.0, 5.0])
    max_speed, min_dist = 0.0, np.inf
    iu = np.triu_indices(40, 1)
    for _ in range(2000):
        w.step(centre - w.cell_positions)
        v = np.hypot(*w.velocities[0, :40].T)
        max_speed = max(max_speed, float(v.max()))
        p = w.cell_positions[0]
        diff = p[:, None] - p[None]
        min_dist = min(min_dist, float(np.sqrt((diff**2).sum(-1))[iu].min()))
    assert np.all(w.states[0, :40] == MOVING)
    assert max_speed < 1.0
    assert min_dist > 0.35
    # the cluster really is packed: mean nearest-neighbour distance near one diameter
    p = w.cell_positions[0]
    diff = p[:, None] - p[None]
    dist = np.sqrt((diff**2).sum(-1)) + np.eye(40) * 99
    assert dist.min(axis=1).mean() < 0.55


def test_arrival_on_touching_the_placode_and_removal():
    w = _world()
    w.reset(positions=np.array([[4.0, 5.0]]))
    steps = 0
    while True:
        res = w.step(np.array([[[1.0, 0.0]]]))
        steps += 1
        if res.terminated[0]:
            break
        gap = np.hypot(*(w.positions[0, 0] - w.placode_positions[0]))
        assert gap > 0.5
    assert w.arrival_step[0, 0] == steps
    assert w.states[0, 0] == REMOVED
    assert np.hypot(*(w.positions[0, 0] - w.placode_positions[0])) <= 0.5
    # an ended world is not stepped again
    before = w.positions.copy()
    res = w.step(np.array([[[1.0, 0.0]]]))
    assert not res.stepped[0] and w.step_count[0] == steps
    np.testing.assert_array_equal(w.positions, before)


def test_chain_arrival_counts_arrived_cells():
    cfg = load_config(
        "leaders_cil",
        [
            "leaders.count=2",
            "arrival.rule=chain",
            "start.layout=explicit",
            "start.positions=[[4.2, 5.0], [3.5, 5.0]]",
        ],
    )
    w = World(cfg)
    w.reset()
    for _ in range(200):
        res = w.step(np.array([[[1.0, 0.0], [1.0, 0.0]]]))
        if res.terminated[0]:
            break
    assert res.terminated[0]
    assert np.all(w.states[0, :2] == ARRIVED)
    assert w.arrival_step[0, 0] < w.arrival_step[0, 1]
    # the second cell touched the first (frozen) cell, not the placode
    assert np.hypot(*(w.positions[0, 1] - w.placode_positions[0])) > 0.5


@pytest.mark.parametrize("rule", ["remove", "stay", "chain"])
def test_arrival_equals_the_all_pairs_check(rule):
    # The arrival test measures distances to target particles only; it must find exactly the
    # cells an all-pairs check finds, world by world, with some cells already frozen.
    cfg = load_config("leaders_followers", [f"arrival.rule={rule}"])
    w = World(cfg, n_worlds=6)
    w.reset([np.random.default_rng(k) for k in range(6)])
    rng = np.random.default_rng(0)
    nc = w.n_cells
    w.positions[:, :nc] = rng.uniform(0.3, 9.7, size=(6, nc, 2))
    w.positions[:, :nc:4, 1] = 9.3  # some cells next to the placode row
    frozen = rng.random((6, nc)) < 0.3
    if rule != "remove":
        w.states[:, :nc][frozen] = ARRIVED
    states = w.states.copy()
    moving = states[:, :nc] == MOVING
    placodes = np.broadcast_to(w.kinds == PLACODE, states.shape)
    target = states == ARRIVED if rule == "chain" else placodes
    dist = np.linalg.norm(w.positions[:, :nc, None] - w.positions[:, None], axis=-1)
    reach = (w.diameters[:nc, None] + w.diameters[None, :]) / 2
    expected = moving & ((dist <= reach) & target[:, None, :]).any(axis=2)
    hit = w._apply_arrival(np.ones(6, dtype=bool))
    assert expected.any() and not expected.all()
    np.testing.assert_array_equal(hit, expected)


def test_lone_cell_senses_no_c3a_of_its_own():
    w = _world("leaders_coa", "leaders.count=1", "leaders.w_local=0.3")
    w.reset(positions=np.array([[2.0, 2.0]]))
    for _ in range(50):
        w.step(np.array([[[1.0, 0.3]]]))
        s = w.sense()
        assert np.all(s.c3a == 0.0)
    assert w.c3a is not None and w.c3a.max() == pytest.approx(1.0)


def test_c3a_of_a_neighbour_points_to_it():
    w = _world(
        "leaders_coa",
        "leaders.count=2",
        "start.layout=explicit",
        "start.positions=[[1.5, 5.0], [3.0, 5.0]]",
    )
    w.reset()
    for _ in range(20):
        w.step(np.zeros((1, 2, 2)))
    s = w.sense()
    np.testing.assert_allclose(s.c3a[0, 0], [1.0, 0.0], atol=1e-9)
    np.testing.assert_allclose(s.c3a[0, 1], [-1.0, 0.0], atol=1e-9)


def test_gradient_policy_single_leader_episode_is_deterministic():
    w = _world()
    pol = GradientPolicy(w.w_local)
    out = []
    for _ in range(2):
        s = w.reset(np.random.default_rng(7))
        n = 0
        while True:
            r = w.step(pol.act(s))
            s = w.sense()
            n += 1
            if r.terminated[0] or r.truncated[0]:
                break
        out.append((n, w.positions.copy()))
    assert out[0][0] == out[1][0]
    np.testing.assert_array_equal(out[0][1], out[1][1])


@pytest.mark.parametrize("scenario", ["leaders_cil", "leaders_coa", "leaders_followers"])
def test_compiled_step_equals_the_reference(scenario):
    """The fused cell-list leapfrog equals the readable dense NumPy path."""
    runs = []
    for neighbors in ("cell_list", "dense"):
        w = _world(scenario, f"physics.neighbors={neighbors}")
        pol = GradientPolicy(w.w_local)
        s = w.reset(np.random.default_rng(5))
        for _ in range(60):
            w.step(pol.act(s), s)
            s = w.sense()
        runs.append((w.positions.copy(), w.velocities.copy(), w.arrival_step.copy()))
    np.testing.assert_allclose(runs[0][0], runs[1][0], rtol=0, atol=1e-10)
    np.testing.assert_allclose(runs[0][1], runs[1][1], rtol=0, atol=1e-10)
    np.testing.assert_array_equal(runs[0][2], runs[1][2])


def test_batched_worlds_equal_single_worlds():
    cfg = load_config("leaders_coa", ["leaders.count=4"])
    starts = [np.random.default_rng(s) for s in (1, 2, 3)]
    batch = World(cfg, n_worlds=3)
    pol = GradientPolicy(batch.w_local)
    s = batch.reset(starts)
    for _ in range(30):
        batch.step(pol.act(s))
        s = batch.sense()
    for b, seed in enumerate((1, 2, 3)):
        one = World(cfg)
        s1 = one.reset(np.random.default_rng(seed))
        for _ in range(30):
            one.step(pol.act(s1))
            s1 = one.sense()
        np.testing.assert_array_equal(one.positions[0], batch.positions[b])
        assert one.c3a_others is not None and batch.c3a_others is not None
        np.testing.assert_array_equal(one.c3a_others[0], batch.c3a_others[b])


def test_ring_sensing_self_bias_of_a_lone_moving_cell_is_as_documented():
    """docs/model/physics.md 2.4: the ring reads the cell's own trail, pointing backwards."""
    w = _world(
        "leaders_coa",
        "leaders.count=1",
        "c3a.sensing=ring",
        "c3a.ring_radius=0.5",
        "placodes.positions=[[9.5, 9.5]]",
    )
    w.reset(positions=np.array([[2.0, 5.0]]))
    for _ in range(60):
        w.step(np.array([[[1.0, 0.0]]]))
    s = w.sense()
    assert 0.04 < s.c3a_norm[0, 0] < 0.08  # measured 0.057
    assert s.c3a[0, 0, 0] < -0.99  # backwards, along its own trail


def _advance(w, steps):
    pol = GradientPolicy(w.w_local)
    for _ in range(steps):
        s = w.sense()
        w.step(pol.act(s), s)


@pytest.mark.parametrize(
    ("scenario", "sets"),
    [
        ("leaders_coa", ["leaders.count=3"]),
        ("leaders_coa", ["leaders.count=3", "c3a.scheme=window"]),
        ("leaders_cil", ["arrival.rule=remove"]),
    ],
)
def test_a_world_loaded_from_its_state_goes_on_as_the_original(scenario, sets):
    """state_dict/load_state_dict: every array the next steps need, the contact acceleration
    and the C3a fields included (a world missing one of them drifts off in a few steps)."""
    cfg = load_config(scenario, sets)
    a = World(cfg, n_worlds=2)
    a.reset([np.random.default_rng(s) for s in (1, 2)])
    _advance(a, 25)
    state = a.state_dict()
    assert {"positions", "velocities", "accel_contact", "arrival_y"} <= set(state)
    assert set(a.field_arrays()) <= set(state)
    b = World(cfg, n_worlds=2)
    b.reset([np.random.default_rng(s) for s in (8, 9)])  # another start, overwritten
    b.load_state_dict(state)
    state["positions"][...] = 0.0  # the state is a copy: the world does not change with it
    _advance(a, 40)
    _advance(b, 40)
    for k, v in a.state_dict().items():
        np.testing.assert_array_equal(v, b.state_dict()[k], err_msg=k)


def test_a_paper_fields_state_switches_a_cheap_world_and_a_wrong_one_is_refused():
    cheap = load_config("leaders_coa", ["leaders.count=3", "c3a.scheme=window"])
    a = World(cheap, n_worlds=2)
    a.reset([np.random.default_rng(s) for s in (1, 2)])
    _advance(a, 5)
    a.use_paper_fields()
    _advance(a, 5)
    b = World(cheap, n_worlds=2)
    b.load_state_dict(a.state_dict())
    assert b.c3a_scheme == "paper" and b.c3a_coarse is None
    np.testing.assert_array_equal(b.c3a_others, a.c3a_others)
    with pytest.raises(ValueError, match="c3a_coarse"):
        b.load_state_dict(World(cheap, n_worlds=2).state_dict())  # cheap fields, paper world
    with pytest.raises(ValueError, match="'positions' has shape"):
        World(cheap, n_worlds=3).load_state_dict(World(cheap, n_worlds=2).state_dict())
