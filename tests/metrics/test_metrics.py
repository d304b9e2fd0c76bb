"""Collective metrics on hand-made trajectories with exactly known answers, and on the world."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from crestrl import metrics as M
from crestrl.config import load_config
from crestrl.experiments import simulate
from crestrl.io.trajectory import Trajectory
from crestrl.kinds import ARRIVED, FOLLOWER, LEADER, MOVING, PLACODE, REMOVED
from crestrl.policies import GradientPolicy
from crestrl.world import World


def _traj(positions, kinds, states=None, velocities=None, steps=None, diameter=0.5):
    pos = np.asarray(positions, dtype=float)
    t, n = pos.shape[:2]
    return Trajectory(
        positions=pos,
        velocities=np.zeros_like(pos) if velocities is None else velocities,
        states=np.full((t, n), MOVING) if states is None else states,
        kinds=np.asarray(kinds),
        diameters=np.full(n, diameter),
        steps=np.arange(t) if steps is None else steps,
        dt=0.1,
        box=10.0,
    )


# ------------------------------------------------------------------ arrival


def test_arrival_steps_first_frame_not_moving():
    # cells: arrives at frame 3 and stays; removed at frame 2; never; then a placode
    states = np.full((5, 4), MOVING)
    states[3:, 0] = ARRIVED
    states[2:, 1] = REMOVED
    states[:, 3] = ARRIVED  # placodes are kept ARRIVED and must not count
    kinds = [LEADER, FOLLOWER, FOLLOWER, PLACODE]
    np.testing.assert_array_equal(M.arrival_steps(states, kinds), [3, 2, -1])
    steps = np.arange(5) * 10 + 100
    np.testing.assert_array_equal(M.arrival_steps(states, kinds, steps), [130, 120, -1])
    traj = _traj(np.zeros((5, 4, 2)), kinds, states=states, steps=steps)
    got = M.arrival_steps(traj)
    assert got.dtype == np.int64
    np.testing.assert_array_equal(got, [130, 120, -1])


def test_group_arrival_ranks():
    arrival = [10 * (i + 1) for i in range(10)]  # 10, 20, ..., 100
    assert M.group_arrival_step(arrival, 0.5) == 50
    assert M.group_arrival_step(arrival, 0.9) == 90
    assert M.group_arrival_step(arrival, 1.0) == 100
    assert M.group_arrival_step(arrival, 0.7) == 70  # 0.7 * 10 = 7.000000000000001
    assert M.group_arrival_step(arrival, 0.01) == 10
    assert M.group_arrival_step(list(reversed(arrival)), 0.5) == 50  # order does not matter
    assert M.first_arrival_step(arrival) == 10


def test_group_arrival_never_and_selection():
    arrival = [5, None, 7, -1, 13, 9, 11, None, None, None]  # 5 of 10 arrived
    assert M.group_arrival_step(arrival, 0.5) == 13
    assert M.group_arrival_step(arrival, 0.9) is None
    assert M.first_arrival_step([None, -1]) is None
    kinds = [LEADER] * 3 + [FOLLOWER] * 7
    assert M.group_arrival_step(arrival, 1.0, kinds=kinds, select=LEADER) is None
    assert M.group_arrival_step(arrival, 0.6, kinds=kinds, select=LEADER) == 7
    assert M.first_arrival_step(arrival, kinds=kinds, select=FOLLOWER) == 9
    with pytest.raises(ValueError, match="fraction"):
        M.group_arrival_step(arrival, 0.0)


def test_group_arrival_from_trajectory():
    states = np.full((4, 3), MOVING)
    states[1:, 0] = REMOVED
    states[3:, 1] = REMOVED
    traj = _traj(np.zeros((4, 3, 2)), [LEADER, LEADER, PLACODE], states=states)
    assert M.group_arrival_step(traj, 0.5) == 1
    assert M.group_arrival_step(traj, 0.9) == 3


# ------------------------------------------------------------------ cohesion


def test_two_cells_in_contact_and_apart():
    frames = np.array(
        [
            [[1.0, 1.0], [1.45, 1.0]],  # overlapping: in contact
            [[1.0, 1.0], [1.55, 1.0]],  # a gap of 0.05
            [[1.0, 1.0], [1.5, 1.0]],  # exactly touching: not "closer than" a diameter
        ]
    )
    np.testing.assert_array_equal(M.cluster_count(frames, diameters=0.5), [1, 2, 2])
    np.testing.assert_array_equal(
        M.cluster_count(frames, diameters=0.5, contact_factor=1.2), [1, 1, 1]
    )
    np.testing.assert_allclose(M.mean_nearest_neighbour_distance(frames), [0.45, 0.55, 0.5])


def test_three_clusters_and_exclusions():
    # a chain of three touching cells, a touching pair, a lone cell, a removed cell touching
    # the lone one, and a placode touching the pair
    pos = np.array(
        [
            [1.0, 1.0],
            [1.4, 1.0],
            [1.8, 1.0],
            [5.0, 5.0],
            [5.0, 5.4],
            [8.0, 8.0],
            [8.4, 8.0],
            [5.0, 5.8],
        ]
    )[None]
    kinds = [LEADER] * 7 + [PLACODE]
    states = np.array([[MOVING, ARRIVED, MOVING, MOVING, MOVING, MOVING, REMOVED, ARRIVED]])
    assert M.cluster_count(pos, states, kinds, diameters=0.5).tolist() == [3]
    # the removed cell counts again when it is in the box
    moving = np.full_like(states, MOVING)
    assert M.cluster_count(pos, moving, kinds, diameters=0.5).tolist() == [3]
    moving[0, 6] = MOVING
    pos2 = pos.copy()
    pos2[0, 6] = [9.5, 9.5]
    assert M.cluster_count(pos2, moving, kinds, diameters=0.5).tolist() == [4]
    # by kind: only the followers
    kinds_f = [FOLLOWER, FOLLOWER, LEADER, LEADER, LEADER, FOLLOWER, LEADER, PLACODE]
    got = M.cluster_count(pos, states, kinds_f, diameters=0.5, select=FOLLOWER)
    assert got.tolist() == [2]  # cells 0-1 touch; cell 5 alone
    # nobody in the box
    gone = np.full_like(states, REMOVED)
    assert M.cluster_count(pos, gone, kinds, diameters=0.5).tolist() == [0]


def test_clusters_per_frame_independent():
    # many frames, spanning more than one internal block, with known counts
    rng = np.random.default_rng(0)
    t = 300
    counts = rng.integers(1, 6, size=t)
    pos = np.zeros((t, 5, 2))
    for f, c in enumerate(counts):
        for i in range(5):
            g = min(i, c - 1)  # cells 0..c-2 apart, the rest stacked in one chain
            pos[f, i] = [2.0 * g + 0.3 * max(0, i - (c - 1)), 1.0]
    np.testing.assert_array_equal(M.cluster_count(pos, diameters=0.5), counts)


def test_nearest_neighbour_selection_and_too_few_cells():
    pos = np.array([[[0.0, 0.0], [3.0, 0.0], [3.0, 4.0]]])
    np.testing.assert_allclose(M.mean_nearest_neighbour_distance(pos), [(3 + 3 + 4) / 3])
    kinds = [LEADER, FOLLOWER, FOLLOWER]
    got = M.mean_nearest_neighbour_distance(pos, kinds=kinds, select=FOLLOWER)
    np.testing.assert_allclose(got, [4.0])
    assert np.isnan(M.mean_nearest_neighbour_distance(pos, kinds=kinds, select=LEADER)[0])


def test_radius_of_gyration_ring_and_edge_cases():
    r, n = 2.5, 12
    a = 2 * np.pi * np.arange(n) / n
    ring = np.stack([5 + r * np.cos(a), 5 + r * np.sin(a)], axis=1)[None]
    np.testing.assert_allclose(M.radius_of_gyration(ring), [r], rtol=1e-12)
    one = np.array([[[3.0, 3.0], [7.0, 7.0]]])
    states = np.array([[MOVING, REMOVED]])
    np.testing.assert_array_equal(M.radius_of_gyration(one, states), [0.0])
    assert np.isnan(M.radius_of_gyration(one, np.full((1, 2), REMOVED))[0])
    # two cells 2 apart: each 1 from the centre
    np.testing.assert_allclose(M.radius_of_gyration(np.array([[[1.0, 1.0], [3.0, 1.0]]])), [1.0])


# ------------------------------------------------------------------ order parameter


def test_order_parameter_aligned_opposite_and_exclusions():
    v0 = 0.2
    vel = np.array(
        [
            [[0.2, 0.0], [0.2, 0.0], [0.2, 0.0]],  # aligned
            [[0.2, 0.0], [-0.2, 0.0], [0.0, 0.0]],  # opposite (+ one at rest)
            [[0.0, 0.2], [0.2, 0.0], [0.0, 0.0]],  # perpendicular pair + one at rest
        ]
    )
    np.testing.assert_allclose(
        M.order_parameter(vel, v0=v0), [1.0, 0.0, np.sqrt(2) * 0.2 / (3 * 0.2)], atol=1e-15
    )
    states = np.full((3, 3), MOVING)
    states[2, 2] = ARRIVED  # frozen cells are not averaged
    np.testing.assert_allclose(M.order_parameter(vel, states, v0=v0)[2], np.sqrt(2) / 2)
    assert np.isnan(M.order_parameter(vel, np.full((3, 3), ARRIVED), v0=v0)).all()
    with pytest.raises(ValueError, match="v0"):
        M.order_parameter(vel, v0=0.0)


def test_terminal_speed_is_what_the_world_reaches():
    cfg = load_config("single_leader")
    v0 = M.terminal_speed(cfg.physics.force_gain, cfg.physics.mass, cfg.physics.tau)
    assert v0 == pytest.approx(0.2)
    world = World(cfg)
    world.reset(positions=np.array([[1.0, 1.0]]))
    for _ in range(80):  # 8 time units = 16 tau
        world.step(np.array([[[1.0, 0.0]]]))
    vel = world.velocities[0][None]  # (1, M, 2)
    order = M.order_parameter(vel, kinds=world.kinds, v0=v0)
    assert order[0] == pytest.approx(1.0, abs=1e-6)


# ------------------------------------------------------------------ leader-front index


def _row_layout(leader_dy, follower_dy, t=5):
    """Two leaders and two followers moving straight up by the given steps, placodes on top."""
    kinds = [LEADER, LEADER, FOLLOWER, FOLLOWER, PLACODE, PLACODE]
    start = np.array([[3.0, 2.0], [6.0, 2.0], [3.0, 1.0], [6.0, 1.0], [3.0, 9.75], [6.0, 9.75]])
    pos = np.repeat(start[None], t, axis=0)
    steps = np.arange(t)[:, None]
    pos[:, :2, 1] += leader_dy * steps
    pos[:, 2:4, 1] += follower_dy * steps
    return pos, kinds


@pytest.mark.parametrize("reference", ["nearest_placode", "row"])
def test_leader_front_index_leaders_ahead_behind(reference):
    pos, kinds = _row_layout(0.25, 0.125)
    assert M.leader_front_index(pos, kinds=kinds, reference=reference) == 1.0
    pos, kinds = _row_layout(0.125, 0.25)
    assert M.leader_front_index(pos, kinds=kinds, reference=reference) == 0.0
    pos, kinds = _row_layout(0.25, 0.25)  # equal progress is not leading
    assert M.leader_front_index(pos, kinds=kinds, reference=reference) == 0.0


def test_leader_front_index_stops_at_first_arrival():
    pos, kinds = _row_layout(0.125, 0.25, t=9)
    pos[5:, :2, 1] += 3.0  # leaders jump ahead from frame 5 on ...
    assert M.leader_front_index(pos, kinds=kinds) == pytest.approx(4 / 8)
    states = np.full((9, 6), MOVING)
    states[5:, 2] = ARRIVED  # ... but a follower arrives at frame 5: frames 1-4 count
    assert M.leader_front_index(pos, states, kinds) == 0.0
    traj = _traj(pos, kinds, states=states)
    assert M.leader_front_index(traj) == 0.0
    # no leaders, or an arrival in frame 1: nothing to count
    assert math.isnan(M.leader_front_index(pos, kinds=[FOLLOWER] * 4 + [PLACODE] * 2))
    states[1:, 0] = ARRIVED
    assert math.isnan(M.leader_front_index(pos, states, kinds))


def test_cell_progress_definitions():
    kinds = [LEADER, PLACODE]
    pos = np.array([[[5.0, 1.0], [5.0, 9.0]], [[8.0, 5.0], [5.0, 9.0]]])
    prog = M.cell_progress(pos, kinds)
    np.testing.assert_allclose(prog, [[0.0], [8.0 - 5.0]])  # distance 8 -> 5
    np.testing.assert_allclose(M.cell_progress(pos, kinds, reference="row"), [[0.0], [4.0]])
    with pytest.raises(ValueError, match="placode"):
        M.cell_progress(pos)


# ------------------------------------------------------------------ windows and summaries


def test_window_mean_inclusive_and_nan():
    values = np.arange(300, dtype=float)
    assert M.window_mean(values, 50, 150) == 100.0
    values[:100] = np.nan
    assert M.window_mean(values, 50, 150) == 125.0
    assert math.isnan(M.window_mean(values, 400, 500))
    assert M.window_mean([1.0, 2.0, 3.0], 10, 20, steps=[10, 20, 30]) == 1.5


def test_summarize_a_simulated_episode_json_ready():
    cfg = load_config("leaders_followers", ["episode.max_steps=200"])
    res = simulate(cfg, lambda w: GradientPolicy(w.w_local), 1, 0, save_trajectories=1)
    ep = res.episodes[0]
    assert ep.trajectory is not None
    traj = ep.trajectory
    got = M.arrival_steps(traj)
    assert [int(s) if s >= 0 else None for s in got] == ep.arrival_steps
    v0 = M.terminal_speed(cfg.physics.force_gain, cfg.physics.mass, cfg.physics.tau)
    s = M.summarize(traj, v0=v0)
    json.dumps(s, allow_nan=False)
    assert s["cells"] == 20
    assert set(s) == {
        "cells",
        "arrived",
        "first_arrival_step",
        "steps_to_50pct",
        "steps_to_90pct",
        "nearest_neighbour_distance",
        "clusters",
        "radius_of_gyration",
        "order",
        "leader_front_index",
    }
    assert 0.0 <= s["leader_front_index"] <= 1.0  # type: ignore[operator]
    assert 0.4 < s["nearest_neighbour_distance"] < 2.0  # type: ignore[operator]
    assert M.summarize(traj, v0=v0, select=FOLLOWER)["cells"] == 15


def test_argument_errors():
    pos = np.zeros((2, 3, 2))
    with pytest.raises(ValueError, match=r"\(T, N, 2\)"):
        M.radius_of_gyration(np.zeros((2, 3)))
    with pytest.raises(ValueError, match="states has shape"):
        M.radius_of_gyration(pos, np.zeros((2, 4)))
    with pytest.raises(ValueError, match="select"):
        M.radius_of_gyration(pos, select=PLACODE)
    with pytest.raises(ValueError, match="diameters"):
        M.cluster_count(pos)
    traj = _traj(pos, [LEADER] * 3)
    with pytest.raises(ValueError, match="not both"):
        M.radius_of_gyration(traj, np.zeros((2, 3)))
