"""crestrl map's machinery: axes and designs (reproducible by seed), the sensitivity indices
on the Ishigami function, and a point's claims and measures."""

import math

import numpy as np
import pytest

from crestrl.config import load_config
from crestrl.errors import ConfigError
from crestrl.reproduce.mapping import (
    Axis,
    cil_pair,
    evaluate_point,
    make_map_spec,
    parse_param,
    plan_map,
    sensitivity,
    studies,
    unit_design,
)

# Few cells, short episodes, cheap fields: a point in a fraction of a second.
TINY_33 = [
    "leaders.count=2",
    "followers.count=3",
    "episode.max_steps=60",
    "c3a.scheme=coarse",
]


@pytest.fixture(scope="module")
def base():
    return load_config("leaders_followers", TINY_33)


# ----------------------------------------------------------------------------- the axes


def test_ranges_log_integers_and_choices_map_the_unit_interval(base):
    lin = parse_param("followers.w_local=0:1", base)
    got = [float(lin.text(u)) for u in (0.0, 0.25, 0.999999)]
    assert got == pytest.approx([0, 0.25, 1.0], abs=1e-5)
    log = parse_param("c3a.decay=0.01:1:log", base)
    assert float(log.text(0.5)) == pytest.approx(0.1)
    count = parse_param("followers.count=2:5", base)
    assert count.integer
    # every integer of 2..5 equally likely
    texts = [count.text(u) for u in np.linspace(0, 1, 400, endpoint=False)]
    assert {t: texts.count(t) for t in set(texts)} == {"2": 100, "3": 100, "4": 100, "5": 100}
    choice = parse_param("c3a.scheme=coarse,window", base)
    assert (choice.text(0.2), choice.text(0.7)) == ("coarse", "window")


@pytest.mark.parametrize(
    ("item", "fragment"),
    [
        ("followers.w_local=1:0", "must be below HI"),
        ("followers.w_local=0.5:0.5", "must be below HI"),
        ("c3a.decay=0:1:log", "log axis needs LO > 0"),
        ("followers.nope=0:1", "no such config key"),
        ("followers=0:1", "is a section"),
        ("c3a.scheme=0:1", "is not a number"),
        ("c3a.enabled=0:1", "is not a number"),
        ("followers.count=1.5:4", "integer bounds"),
        ("followers.w_local=a:1", "is not a number"),
        ("followers.w_local=0:1:ln", "expected a range"),
        ("followers.w_local=0.5", "expected a range"),
        ("followers.w_local", "expected KEY="),
        ("c3a.scheme=coarse,coarse", "more than once"),
        ("seed=0:10", "same starts"),
    ],
)
def test_bad_params_are_refused_in_one_line(base, item, fragment):
    with pytest.raises(ConfigError, match=fragment) as info:
        parse_param(item, base)
    assert "\n" not in str(info.value)


@pytest.mark.parametrize(
    ("design", "points", "fragment"),
    [
        ("sobol", 6, "power of two"),
        ("saltelli", 6, "power of two"),
        ("lhs", 20000, "more than 10000"),
        ("saltelli", 4096, "makes 16384 points"),
        ("grid", 4, "expected one of"),
    ],
)
def test_designs_that_cannot_be_made_are_refused(base, design, points, fragment):
    with pytest.raises(ConfigError, match=fragment):
        make_map_spec(
            base,
            ["followers.w_local=0:1", "c3a.decay=0.01:1:log"],
            points=points,
            starts=2,
            design=design,
        )


def test_a_value_the_config_refuses_names_its_point(base):
    spec = make_map_spec(base, ["c3a.window_half_width=1:3"], points=4, starts=2, design="lhs")
    with pytest.raises(ConfigError, match=r"map point \d+ \(c3a.window_half_width=\d\)"):
        plan_map(spec)


@pytest.mark.parametrize("design", ["sobol", "lhs", "saltelli"])
def test_the_design_is_reproducible_by_seed(design):
    a, b = unit_design(design, 16, 3, seed=7), unit_design(design, 16, 3, seed=7)
    assert np.array_equal(a, b)
    assert not np.array_equal(a, unit_design(design, 16, 3, seed=8))
    assert a.shape == ((16 * 5, 3) if design == "saltelli" else (16, 3))
    assert a.min() >= 0.0 and a.max() <= 1.0


def test_every_point_runs_the_same_starts(base):
    spec = make_map_spec(
        base, ["followers.w_local=0:1", "c3a.decay=0.01:1:log"], points=8, starts=2, design="lhs"
    )
    points = plan_map(spec)
    again = plan_map(spec)
    assert [p.sets for p in points] == [p.sets for p in again]
    assert len({p.sets for p in points}) == 8
    seeds = {load_config_toml(p.config_toml).seed for p in points}
    assert seeds == {base.seed}


def load_config_toml(text):
    import tomllib

    from crestrl.config import resolve_config

    return resolve_config(tomllib.loads(text))


# ----------------------------------------------------------------------------- sensitivity

ISHIGAMI_S1 = (0.314, 0.442, 0.0)
ISHIGAMI_ST = (0.558, 0.442, 0.244)


def _ishigami(axes, unit):
    out = []
    for u in unit:
        x1, x2, x3 = (float(a.text(v)) for a, v in zip(axes, u, strict=True))
        out.append(math.sin(x1) + 7 * math.sin(x2) ** 2 + 0.1 * x3**4 * math.sin(x1))
    return out


@pytest.mark.parametrize(("design", "n"), [("saltelli", 1024), ("lhs", 1024), ("sobol", 1024)])
def test_ishigami_indices_are_recovered(design, n):
    axes = [Axis(f"x{i}", -math.pi, math.pi) for i in (1, 2, 3)]
    unit = unit_design(design, n, 3, seed=0)
    rows = sensitivity([a.key for a in axes], unit, _ishigami(axes, unit), design, seed=0)
    assert [r["S1"] for r in rows] == pytest.approx(ISHIGAMI_S1, abs=0.05)
    assert all(r["S1_conf"] is not None and 0 < r["S1_conf"] < 0.15 for r in rows)
    if design == "saltelli":
        assert {r["method"] for r in rows} == {"sobol"}
        assert [r["ST"] for r in rows] == pytest.approx(ISHIGAMI_ST, abs=0.05)
        assert all(0 < r["ST_conf"] < 0.15 for r in rows)
    else:
        assert {r["method"] for r in rows} == {"rbd_fast"}
        assert all(r["ST"] is None for r in rows)  # no total order from given data


def test_a_constant_or_undefined_measure_has_a_note_and_no_indices():
    unit = unit_design("lhs", 64, 2, seed=0)
    rows = sensitivity(["a", "b"], unit, [1.0] * 64, "lhs")
    assert [r["note"] for r in rows] == ["constant over the map"] * 2
    assert all(r["S1"] is None for r in rows)
    rows = sensitivity(["a", "b"], unit[:8], list(unit[:8, 0]), "lhs")
    assert "too few" in rows[0]["note"]


# ----------------------------------------------------------------------------- one point


def test_which_claims_a_config_decides():
    assert studies(load_config("leaders_followers")) == (False, True)
    assert studies(load_config("leaders_coa")) == (True, False)
    assert studies(load_config("leaders_cil")) == (False, False)  # no CoA to pair with
    pair = cil_pair(load_config("leaders_coa"))
    assert (pair.c3a.enabled, pair.leaders.w_local) == (False, 0.0)


def test_a_point_decides_the_claims_of_its_study(base):
    result = evaluate_point(base, 2)
    verdicts = result["verdicts"]
    assert sorted(verdicts) == ["3.3-all-arrive", "3.3-group", "3.3-lead", "3.3-leaders-arrive"]
    assert all(v.holds is None for v in verdicts.values())  # 2 starts: too few to decide
    m = result["measures"]
    assert m["follower_distance_closed"] is not None
    assert m["follower_distance_closed_no_leaders"] is not None
    assert m["steps_to_90pct_cil"] is None  # a 3.2 measure
    assert len(result["rows"]["with_leaders"]) == len(result["rows"]["no_leaders"]) == 2


def test_a_point_maps_the_heights_at_which_its_cells_were_counted_arrived():
    # a start just below the placode row (centres at y = 9.75): cells arrive within the cap
    near = load_config("leaders_followers", [*TINY_33, "start.region=[2.5, 7.5, 8.2, 9.0]"])
    result = evaluate_point(near, 2)
    own = result["rows"]["with_leaders"]
    heights = [r["arrival_height"] for r in own]
    lowest = [r["lowest_arrival_height"] for r in own]
    assert all(h is not None for h in heights)
    assert all(8.0 < low <= h <= 9.75 for low, h in zip(lowest, heights, strict=True))
    m = result["measures"]
    assert m["arrival_height"] == pytest.approx(np.mean(heights))
    assert m["lowest_arrival_height"] == pytest.approx(np.mean(lowest))
