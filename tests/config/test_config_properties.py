"""Property-based tests of the config: every invalid ``--set`` value is refused by the CLI in
one line with exit 2 before any work and with nothing written; every valid one runs a short
episode whose state stays finite and inside the box.

The invalid values are drawn from the limits each field declares (``min``, ``max``, ``gt``),
its type and its choices, so a new field is covered without editing this file. The default
run draws a few dozen examples; the ``slow`` run draws many more.
"""

from __future__ import annotations

import contextlib
import dataclasses
import io
import math
import tempfile
import typing
from pathlib import Path
from typing import Any, Literal
from unittest import mock

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import crestrl.commands.runs as runs
from crestrl.cli import main
from crestrl.config import MAX_PARTICLE_DT, Config, load_config
from crestrl.experiments.simulate import simulate
from crestrl.policies import GradientPolicy


def _scalar_fields() -> list[tuple[str, Any, dict[str, Any]]]:
    """(section.key, type, metadata) of every scalar field of every section."""
    out = []
    top = typing.get_type_hints(Config)
    for sec in dataclasses.fields(Config):
        tp = top[sec.name]
        if not (dataclasses.is_dataclass(tp) and isinstance(tp, type)):
            continue
        hints = typing.get_type_hints(tp)
        for f in dataclasses.fields(tp):
            if typing.get_origin(hints[f.name]) is tuple:
                continue
            out.append((f"{sec.name}.{f.name}", hints[f.name], dict(f.metadata)))
    return out


FIELDS = _scalar_fields()


def _toml(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        if math.isnan(value):
            return "nan"
        if math.isinf(value):
            return "inf" if value > 0 else "-inf"
        return repr(value)
    if isinstance(value, str):
        return f'"{value}"'
    return str(value)


@st.composite
def invalid_override(draw: st.DrawFn) -> tuple[str, str]:
    """A ``section.key=value`` that breaks one rule of one field: its limits, type or choices."""
    key, tp, meta = draw(st.sampled_from(FIELDS))
    options: list[st.SearchStrategy[Any]] = []
    if tp is float or tp is int:
        small = st.floats(1e-6, 1e6) if tp is float else st.integers(1, 10**6)
        if "min" in meta:
            options.append(small.map(lambda d: meta["min"] - d))
        if "max" in meta:
            options.append(small.map(lambda d: meta["max"] + d))
        if "gt" in meta:
            options.append(small.map(lambda d: meta["gt"] - d) | st.just(meta["gt"]))
        options.append(st.text("abcxyz", min_size=1, max_size=5).map(lambda s: f'"{s}"'))
        options.append(st.booleans())
        if tp is float:
            options.append(st.sampled_from([math.nan, math.inf, -math.inf]))
        else:
            options.append(st.floats(0.5, 1e6).filter(lambda v: v != int(v)))
    elif tp is bool:
        options.append(st.integers(0, 5) | st.just('"yes"'))
    elif typing.get_origin(tp) is Literal:
        choices = typing.get_args(tp)
        options.append(st.text("qwz_", min_size=1, max_size=6).filter(lambda s: s not in choices))
    else:  # str
        options.append(st.integers(0, 9) | st.booleans())
    value = draw(st.one_of(options))
    text = value if isinstance(value, str) and value.startswith('"') else _toml(value)
    return key, f"{key}={text}"


def _refused_before_work(override: str, key: str) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "out"
        err = io.StringIO()
        started = mock.Mock(side_effect=AssertionError("work started"))
        with mock.patch.object(runs, "write_simulation", started), contextlib.redirect_stderr(err):
            code = main(["simulate", "single_leader", "--set", override, "--out", str(out)])
        lines = err.getvalue().strip().splitlines()
        assert code == 2, (override, err.getvalue())
        assert len(lines) == 1 and lines[0].startswith("crestrl: error: "), lines
        assert key.split(".")[1] in lines[0], (override, lines[0])
        assert list(Path(tmp).iterdir()) == []
        started.assert_not_called()


@settings(max_examples=40, deadline=None)
@given(invalid_override())
def test_invalid_values_are_refused_in_one_line(case):
    _refused_before_work(case[1], case[0])


@st.composite
def valid_overrides(draw: st.DrawFn) -> list[str]:
    """Values inside every documented bound, over the keys that shape an episode."""
    c3a = draw(st.booleans())
    dt_ms = draw(st.integers(10, round(MAX_PARTICLE_DT * 1000)))
    sets = {
        "seed": draw(st.integers(0, 2**31)),
        "box.size": draw(st.integers(6, 14)),
        "leaders.count": draw(st.integers(1, 6)),
        "leaders.w_local": draw(st.floats(0.0, 1.0)) if c3a else 0.0,
        "c3a.enabled": c3a,
        "c3a.sensing": draw(st.sampled_from(["others", "ring"])),
        "physics.dt": dt_ms / 1000,
        "physics.tau": draw(st.floats(0.1, 2.0)),
        "physics.mass": draw(st.floats(0.5, 4.0)),
        "physics.force_gain": draw(st.floats(0.0, 1.0)),
        "physics.force_law": draw(st.sampled_from(["constant", "proportional"])),
        "physics.rest_without_cue": draw(st.booleans()),
        "physics.neighbors": draw(st.sampled_from(["cell_list", "dense"])),
        "arrival.rule": draw(st.sampled_from(["remove", "stay", "chain"])),
        "sdf1.boundary": draw(st.sampled_from(["zero_flux", "absorbing"])),
        "sdf1.warmup_time": draw(st.floats(0.1, 5.0)),
        "episode.max_steps": 40,
    }
    return [f"{k}={_toml(v)}" for k, v in sets.items()]


def _runs_finite(overrides: list[str]) -> None:
    cfg = load_config("single_leader", overrides)
    res = simulate(cfg, lambda w: GradientPolicy(w.w_local), 1, cfg.seed, save_trajectories=1)
    traj = res.episodes[0].trajectory
    assert traj is not None
    assert np.isfinite(traj.positions).all() and np.isfinite(traj.velocities).all()
    r = cfg.cells.diameter / 2
    assert (traj.positions > -r).all() and (traj.positions < cfg.box.size + r).all()


@settings(max_examples=15, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(valid_overrides())
def test_valid_values_run_an_episode_with_finite_state(overrides):
    _runs_finite(overrides)


@pytest.mark.slow
@settings(max_examples=400, deadline=None)
@given(invalid_override())
def test_invalid_values_are_refused_in_one_line_many(case):
    _refused_before_work(case[1], case[0])


@pytest.mark.slow
@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(valid_overrides())
def test_valid_values_run_an_episode_with_finite_state_many(overrides):
    _runs_finite(overrides)
