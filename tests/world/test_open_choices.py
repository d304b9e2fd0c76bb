"""The paper's open choices as config keys (docs/model/open-choices.md 2.19): C3a source strength
per kind on every scheme (compiled = reference), the force law and cue mix per kind, chain arrival
within a distance of the placodes and the height each cell arrived at."""

from __future__ import annotations

import numpy as np
import pytest

from crestrl.config import load_config
from crestrl.fields import Grid, diffuse_reference
from crestrl.fields import nested as ne
from crestrl.fields.diffusion import held_values
from crestrl.fields.gradient import unit
from crestrl.policies.rules import rule_directions
from crestrl.world import ARRIVED, MOVING, World

# Two leaders, two followers, at rest and touching in pairs (their disks share nodes).
FOUR = [
    "leaders.count=2",
    "followers.count=2",
    "start.layout=explicit",
    "start.positions=[[4.0, 5.0], [4.5, 5.0], [5.0, 5.0], [6.0, 5.4]]",
]
STEPS = 3


def _world(*sets: str) -> World:
    w = World(load_config("leaders_followers", [*FOUR, *sets]))
    w.reset()
    for _ in range(STEPS):
        w.step(np.zeros((1, 4, 2)))
    return w


def _reference_paper(w: World, sources: list[int]) -> np.ndarray:
    cfg = w.config
    table = w.grid.source_table(w.positions[0, :4], cfg.cells.diameter / 2)
    nodes, vals = held_values(table[sources], w.c3a_values[sources])
    r = cfg.c3a.diffusivity * cfg.c3a.dt / cfg.grid.spacing**2
    c = np.zeros(w.grid.shape)
    for _ in range(STEPS):
        c = diffuse_reference(
            c, nodes, vals, r, cfg.c3a.decay * cfg.c3a.dt, cfg.c3a.boundary, cfg.c3a_substeps
        )
    return c


@pytest.mark.parametrize(
    "sets",
    [
        ["c3a.leader_source_factor=0.5", "c3a.follower_source_factor=0.0"],
        ["c3a.follower_source_factor=0.3", "c3a.decay=2.0", "c3a.boundary=absorbing"],
    ],
)
def test_paper_fields_hold_each_kind_at_its_value(sets):
    w = _world(*sets)
    assert w.c3a_others is not None and w.c3a is not None
    for cell in range(4):
        others = [j for j in range(4) if j != cell]
        np.testing.assert_allclose(
            w.c3a_others[0, cell], _reference_paper(w, others), rtol=0, atol=1e-12
        )
    np.testing.assert_allclose(w.c3a[0], _reference_paper(w, [0, 1, 2, 3]), rtol=0, atol=1e-12)


def test_a_kind_of_factor_zero_holds_nothing():
    w = _world("c3a.follower_source_factor=0.0")
    # The followers' C3a is gone: leader 0 senses leader 1 only, and a follower field is
    # exactly the leaders' field.
    np.testing.assert_allclose(w.c3a_others[0, 0], _reference_paper(w, [1]), atol=1e-12)
    np.testing.assert_array_equal(w.c3a_others[0, 2], w.c3a_others[0, 3])
    none = _world("c3a.leader_source_factor=0.0", "c3a.follower_source_factor=0.0")
    assert not none.c3a.any() and not none.c3a_others.any()  # no source, no sink


@pytest.mark.parametrize("scheme", ["coarse", "window"])
@pytest.mark.parametrize(
    "sets",
    [
        ["c3a.leader_source_factor=0.5"],
        ["c3a.follower_source_factor=0.0", "c3a.decay=1.0", "c3a.boundary=absorbing"],
        ["c3a.diffusivity=0.5", "c3a.leader_source_factor=0.2"],
    ],
)
def test_cheap_schemes_honour_values_decay_diffusivity_and_walls(scheme, sets):
    w = _world(f"c3a.scheme={scheme}", *sets)
    cfg, c = w.config, w.config.c3a
    cg = Grid(cfg.box.size, c.coarse_spacing)
    pos = w.positions[0, :4]
    half = c.window_half_width if scheme == "window" else 0
    dt_c, dt_w = cfg.physics.dt / c.coarse_substeps, cfg.physics.dt / c.window_substeps
    kw = {
        "r_coarse": c.diffusivity * dt_c / c.coarse_spacing**2,
        "decay_coarse": c.decay * dt_c,
        "r_window": c.diffusivity * dt_w / cfg.grid.spacing**2,
        "decay_window": c.decay * dt_w,
        "coarse_substeps": c.coarse_substeps,
        "window_substeps": c.window_substeps,
    }
    assert w.c3a_coarse is not None and w.c3a_window is not None
    for f in range(4):
        src = [j for j in range(4) if j != f]
        coarse = np.zeros(cg.shape)
        size = 2 * half + 1 if half else 0
        win, origin = np.zeros((size, size)), (-1, -1)
        for _ in range(STEPS):
            if half:
                coarse, win, origin = ne.nested_step_reference(
                    coarse,
                    win,
                    origin,
                    pos[f],
                    pos[src],
                    grid=w.grid,
                    coarse_grid=cg,
                    radius=0.25,
                    value=w.c3a_values[src],
                    boundary=c.boundary,
                    **kw,
                )
            else:
                coarse = ne.coarse_step_reference(
                    coarse,
                    pos[src],
                    coarse_grid=cg,
                    radius=0.25,
                    value=w.c3a_values[src],
                    r=kw["r_coarse"],
                    decay_dt=kw["decay_coarse"],
                    boundary=c.boundary,
                    substeps=c.coarse_substeps,
                )
        np.testing.assert_allclose(w.c3a_coarse[0, f], coarse, rtol=0, atol=1e-12)
        if half:
            np.testing.assert_allclose(w.c3a_window[0, f], win, rtol=0, atol=1e-12)


def test_force_law_per_kind_defaults_to_physics():
    w = World(load_config("leaders_followers", [*FOUR, "leaders.force_law=proportional"]))
    s = w.reset()
    mag = w.self_force_magnitude(s)
    cue = (1 - w.w_local) * s.sdf1_norm + w.w_local * s.c3a_norm
    gain = w.config.physics.force_gain
    np.testing.assert_array_equal(mag[0, :2], gain * cue[0, :2])
    assert w.proportional.tolist() == [True, True, False, False]
    base = World(load_config("leaders_followers", [*FOUR, "physics.force_law=proportional"]))
    assert base.proportional.all()  # 'physics' inherits the global law
    assert World(load_config("leaders_followers", FOUR)).proportional.sum() == 0


def test_raw_cue_mix_weighs_the_gradients():
    w = _world("leaders.cue_mix=raw")
    s = w.sense()
    d = rule_directions(s, w.w_local)
    wl = w.w_local[:, None]
    raw = (1 - wl) * s.sdf1[0] * s.sdf1_norm[0, :, None] + wl * s.c3a[0] * s.c3a_norm[0, :, None]
    np.testing.assert_allclose(d[0, :2], unit(raw)[:2], atol=1e-12)
    mixed = unit((1 - wl) * s.sdf1[0] + wl * s.c3a[0])
    np.testing.assert_allclose(d[0, 2:], mixed[2:], atol=1e-12)  # followers keep 'unit'
    assert not np.allclose(d[0, :2], mixed[:2])  # C3a is far weaker than Sdf1 here
    plain = _world()
    np.testing.assert_array_equal(
        rule_directions(plain.sense(), plain.w_local)[0], unit((1 - wl) * s.sdf1[0] + wl * s.c3a[0])
    )


# A column of touching cells below the placode at x = 5.25, from just below the row (gap
# 0.01) down to y = 4.24; every cell is pushed up.
COLUMN = [[5.25, round(9.24 - 0.5 * k, 2)] for k in range(11)]
UP = np.tile([0.0, 1.0], (1, 11, 1))
CHAIN = [
    "leaders.count=1",
    "followers.count=10",
    "leaders.w_local=0",
    "followers.w_local=0",
    "c3a.enabled=false",
    "start.layout=explicit",
    f"start.positions={COLUMN}",
]


def _chain(*sets: str, steps: int = 60) -> World:
    w = World(load_config("leaders_followers", [*CHAIN, *sets]))
    w.reset()
    for _ in range(steps):
        w.step(UP)
    return w


def test_chain_far_below_the_row_arrives_only_without_a_limit():
    today = _chain()
    assert (today.states[0, :11] == ARRIVED).all()  # the whole column, down to y = 4.24
    # Frozen where they were counted: the height recorded is where each cell stays.
    np.testing.assert_array_equal(today.arrival_y[0], today.positions[0, :11, 1])
    assert today.arrival_y[0, -1] < 4.5  # 10.7 diameters below the placode centres
    assert np.all(np.diff(today.arrival_step[0]) > 0)  # one after the other, top first
    near = _chain("arrival.chain_max_distance=1.8")
    arrived = near.arrival_step[0] >= 0
    assert arrived.tolist() == [True] * 3 + [False] * 8  # y = 9.25, 8.75, 8.25 only
    assert (near.states[0, 3:11] == MOVING).all()
    np.testing.assert_allclose(near.arrival_y[0, :3], [9.25, 8.76, 8.27], atol=0.01)
    assert np.isnan(near.arrival_y[0, 3:]).all()
    near.reset()
    assert np.isnan(near.arrival_y).all()
