"""Limits before work (issue 31) end to end: every integer option and every config count has a
maximum, and whatever sizes memory or time is refused in one line (exit 2, no traceback)
before the work, or the allocation, starts.

The property test at the end feeds oversized values to every command, for every count or size
option and config key, and measures the time and the Python memory (tracemalloc, which NumPy
reports to) of each refusal.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import pickle
import time
import tracemalloc
import typing

import numpy as np
import pytest
import torch
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import crestrl.config
import crestrl.errors
from crestrl.agents.ddpg import DDPG
from crestrl.cli import build_parser, main
from crestrl.config import MAX_LIST_LENGTH, Config, DDPGConfig, load_config
from crestrl.experiments.sweep import MAX_SWEEP_RUNS
from crestrl.io.manifest import write_manifest
from crestrl.training.actors import ACTORS_FORMAT, ACTORS_KIND

MIB = 2**20


class WorkStarted(AssertionError):
    pass


@pytest.fixture
def no_work(monkeypatch):
    """Fail if a command gets past its checks into the work itself."""
    import crestrl.commands.demo as demo
    import crestrl.commands.runs as runs

    def started(*args, **kwargs):
        raise WorkStarted("the work started before the bad input was refused")

    for name in ("write_simulation", "train_command", "evaluate_command", "sweep_command"):
        monkeypatch.setattr(runs, name, started)
    monkeypatch.setattr(demo, "run_demo", started)


def _one_line(capsys, args) -> str:
    try:
        code = main(args)
    except SystemExit as exc:  # argparse refuses an option while parsing
        code = exc.code
    err = capsys.readouterr().err
    assert code == 2, err
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert "Traceback" not in err
    return lines[0]


# ----------------------------------------------------------------------------- options


def _int_options() -> list[tuple[str, str, int, int]]:
    """(command, option, low, high) of every option whose type is a bounded integer."""
    parser = build_parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    out = []
    for name, p in sub.choices.items():
        for action in p._actions:
            high = getattr(action.type, "high", None)
            if high is not None:
                out.append((name, action.option_strings[0], action.type.low, high))
    return out


def test_every_integer_option_has_a_maximum():
    parser = build_parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    for name, p in sub.choices.items():
        for action in p._actions:
            if action.type is int or (action.type is not None and action.type.__name__ == "parse"):
                assert hasattr(action.type, "high"), f"{name} {action.option_strings}"
    found = {(c, o) for c, o, _, _ in _int_options()}
    for expected in [
        ("simulate", "--episodes"),
        ("evaluate", "--episodes"),
        ("sweep", "--seeds"),
        ("sweep", "--jobs"),
        ("reproduce", "--jobs"),
        ("train", "--rollout-workers"),
        ("render", "--pixels"),
        ("render", "--episode"),
        ("demo", "--train-steps"),
        ("reproduce", "--train-seeds"),
        ("simulate", "--seed"),
    ]:
        assert expected in found


def test_sweep_seeds_above_the_maximum_are_refused_at_once(capsys, tmp_path):
    start = time.perf_counter()
    line = _one_line(
        capsys,
        [*CONFIG_COMMANDS["sweep"], "--seeds", "100000000", "--out", str(tmp_path / "s")],
    )
    assert (
        line
        == "crestrl sweep: error: argument --seeds: 100000000 must be at most 1000 (see --help)"
    )
    assert time.perf_counter() - start < 5


def test_a_sweep_of_too_many_runs_is_refused_before_planning(capsys, tmp_path, monkeypatch):
    import crestrl.experiments.sweep as sweep

    def planned(*args, **kwargs):
        raise AssertionError("a combination was planned")

    monkeypatch.setattr(sweep, "resolve_with", planned)
    values = ",".join(str(i) for i in range(100))
    start = time.perf_counter()
    line = _one_line(
        capsys,
        [
            *("sweep", "single_leader", "--grid", f"train.log_every={values}"),
            *("--grid", f"train.checkpoint_every={values}", "--out", str(tmp_path / "s")),
        ],
    )
    assert line == (
        "crestrl: error: the sweep has 10000 runs (10000 combinations x 1 seeds); at most "
        f"{MAX_SWEEP_RUNS}: sweep fewer values or seeds, or split it"
    )
    assert time.perf_counter() - start < 5
    assert not (tmp_path / "s").exists()


def test_render_pixels_above_the_maximum_are_refused(capsys, tmp_path):
    line = _one_line(
        capsys, ["render", "x.npz", "--out", str(tmp_path / "v.gif"), "--pixels", "100000"]
    )
    assert (
        line == "crestrl render: error: argument --pixels: 100000 must be at most 4096 (see --help)"
    )


def test_a_render_that_cannot_fit_is_refused_before_drawing(monkeypatch):
    from crestrl.drawing import video
    from crestrl.io.trajectory import Trajectory

    n, frames = 3, 200
    traj = Trajectory(
        positions=np.full((frames, n, 2), 5.0),
        velocities=np.zeros((frames, n, 2)),
        states=np.zeros((frames, n), dtype=np.int8),
        kinds=np.array([0, 1, 2], dtype=np.int8),
        diameters=np.full(n, 0.5),
        steps=np.arange(frames),
        dt=0.1,
        box=10.0,
    )
    monkeypatch.setattr(crestrl.config, "available_memory", lambda: 256 * MIB)
    monkeypatch.setattr(video, "FrameRenderer", None)  # drawing would fail the test
    with pytest.raises(
        crestrl.config.ConfigError, match=r"rendering 4 panel.*needs about .*frames"
    ):
        video.render_many([traj] * 4, "x.gif", pixels=2048, field="none", progress=False)


# ----------------------------------------------------------------------------- saved networks


def _run_with(tmp_path, leader_pt):
    run = tmp_path / "run"
    (run / "final").mkdir(parents=True)
    (run / "config.toml").write_text(load_config("single_leader").to_toml())
    leader_pt(run / "final" / "leader.pt")
    return run


def _state(hidden=(8,), obs_dim=2, **changes):
    agent = DDPG(2, DDPGConfig(hidden=(8,), memory_size=64, learning_starts=0), seed=0)
    state = agent.state_dict(include_replay=False)
    state["config"] = {**state["config"], "hidden": list(hidden), **changes}
    state["obs_dim"] = obs_dim
    return state


@pytest.mark.parametrize(
    ("state", "fragment"),
    [
        (_state(hidden=(1_000_000, 1_000_000)), "has a layer of 1000000 units; at most 4096"),
        (_state(obs_dim=10**9), "obs_dim = 1000000000 is out of range; it must be in 1..6"),
        (_state(memory_size=10**12), "memory_size = 1000000000000 is out of range"),
    ],
)
def test_evaluate_checks_saved_shapes_before_building(capsys, tmp_path, no_work, state, fragment):
    # no_work keeps evaluate_command out, so the networks are read as evaluate reads them.
    from crestrl.training.actors import load_agents

    run = _run_with(tmp_path, lambda p: torch.save(state, p))
    tracemalloc.start()
    try:
        with pytest.raises(crestrl.errors.CrestrlError) as info:
            load_agents(run)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert fragment in str(info.value)
    assert peak < 50 * MIB


def test_a_pickled_checkpoint_is_refused_without_torch_s_advice(capsys, tmp_path, no_work):
    from crestrl.training.actors import load_agents

    run = _run_with(tmp_path, lambda p: p.write_bytes(pickle.dumps({"x": print})))
    with pytest.raises(crestrl.errors.CrestrlError) as info:
        load_agents(run)
    msg = str(info.value)
    assert msg == (
        f"{run / 'final' / 'leader.pt'} is not a readable crestrl network (it holds pickled "
        "Python objects besides tensors and plain data, which crestrl never loads)"
    )
    assert "weights_only" not in msg and "\n" not in msg
    assert "weights_only" not in capsys.readouterr().err


def test_an_actor_file_is_checked_by_its_array_headers(tmp_path):
    """An exported actor whose .npz claims a huge array is refused from its header alone."""
    from crestrl.training.actors import load_actors

    d = tmp_path / "actors"
    d.mkdir()
    (d / "config.toml").write_text(load_config("single_leader").to_toml())
    cfg = dataclasses.asdict(DDPGConfig(hidden=(8,), memory_size=64, learning_starts=0))
    meta = np.array(json.dumps({"obs_dim": 2, "config": cfg, "actor": "online"}))
    np.savez(d / "leader.npz", meta=meta, **{"net.0.weight": np.zeros((8, 2), np.float32)})
    # Rewrite the weight's header to claim 10^10 floats (the data stays a few bytes).
    import zipfile

    with zipfile.ZipFile(d / "leader.npz") as z:
        members = {n: z.read(n) for n in z.namelist()}
    header = np.lib.format
    import io

    buf = io.BytesIO()
    header.write_array_header_2_0(
        buf, {"descr": "<f4", "fortran_order": False, "shape": (100_000, 100_000)}
    )
    members["net.0.weight.npy"] = buf.getvalue() + b"\0" * 64
    with zipfile.ZipFile(d / "leader.npz", "w") as z:
        for n, data in members.items():
            z.writestr(n, data)
    write_manifest(d, kind=ACTORS_KIND, version=ACTORS_FORMAT, groups=["leader"])
    tracemalloc.start()
    try:
        with pytest.raises(crestrl.errors.CrestrlError) as info:
            load_actors(d)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert "array 'net.0.weight' of shape [100000, 100000] is 40000000000 bytes; at most" in str(
        info.value
    )
    assert peak < 50 * MIB


# ----------------------------------------------------------------------------- the property


def _config_limits() -> list[tuple[str, typing.Any, dict]]:
    out = []
    top = typing.get_type_hints(Config)
    for sec in dataclasses.fields(Config):
        tp = top[sec.name]
        if not (dataclasses.is_dataclass(tp) and isinstance(tp, type)):
            out.append((sec.name, tp, dict(sec.metadata)))
            continue
        hints = typing.get_type_hints(tp)
        for f in dataclasses.fields(tp):
            if hints[f.name] is int or typing.get_origin(hints[f.name]) is tuple:
                out.append((f"{sec.name}.{f.name}", hints[f.name], dict(f.metadata)))
    return out


CONFIG_KEYS = _config_limits()
OPTIONS = _int_options()
#: The commands a --set reaches, with what each needs besides it.
CONFIG_COMMANDS = {
    "simulate": ["simulate", "single_leader", "--episodes", "2"],
    "train": ["train", "single_leader"],
    "sweep": ["sweep", "single_leader", "--grid", "leaders.w_local=0,1"],
    "map": ["map", "leaders_coa", "--param", "c3a.decay=0.01:1"],
}
#: A valid command line around each option (the option's own value is appended).
OPTION_BASES = {
    "simulate": ["simulate", "single_leader"],
    "train": ["train", "single_leader"],
    "evaluate": ["evaluate", "RUN"],
    "sweep": ["sweep", "single_leader", "--grid", "leaders.w_local=0,1"],
    "demo": ["demo"],
    "render": ["render", "x.npz"],
    "view": ["view", "RUN", "--out", "x.html"],
    "reproduce": ["reproduce", "fig5"],
    "export-pretrained": ["export-pretrained", "DIR"],
    "bench": ["bench"],
    "map": ["map", "leaders_coa", "--param", "c3a.decay=0.01:1"],
}


def test_every_command_with_a_bounded_option_has_a_base_line():
    assert {command for command, *_ in OPTIONS} <= set(OPTION_BASES)


def _oversized_int(high: int) -> st.SearchStrategy[int]:
    return st.one_of(
        st.integers(high + 1, high + 1000),
        st.integers(high + 1, 2**64),
        st.integers(2**64, 10**4000),
    )


@st.composite
def _oversized_case(draw) -> tuple[str, list[str]]:
    """(what, argv): one command with one count or size beyond its maximum."""
    if draw(st.booleans()):
        command, option, _, high = draw(st.sampled_from(OPTIONS))
        value = draw(_oversized_int(high))
        return f"{command} {option}", [*OPTION_BASES[command], option, str(value)]
    key, tp, meta = draw(st.sampled_from(CONFIG_KEYS))
    command = draw(st.sampled_from(sorted(CONFIG_COMMANDS)))
    if tp is int:
        text = str(draw(_oversized_int(meta["max"])))
    elif key.endswith(".hidden"):  # too many layers, one too wide, or too many parameters
        text = draw(
            st.one_of(
                st.integers(17, 1000).map(lambda n: "[" + "8," * n + "]"),
                st.integers(4097, 10**12).map(lambda w: f"[64,{w}]"),
                st.integers(3, 16).map(lambda n: "[" + "4096," * n + "]"),
            )
        )
    else:
        n = draw(st.integers(MAX_LIST_LENGTH + 1, 3 * MAX_LIST_LENGTH))
        text = "[" + "0," * n + "]"
    return f"{command} --set {key}", [*CONFIG_COMMANDS[command], "--set", f"{key}={text}"]


def _check_refused(capsys, tmp_path, case) -> None:
    what, argv = case
    argv = [a.replace("RUN", str(tmp_path / "run")) for a in argv]
    argv += ["--out", str(tmp_path / "out")] if "--out" not in argv else []
    if argv[0] == "bench":
        argv += ["--smoke"]
    tracemalloc.start()
    start = time.perf_counter()
    try:
        try:
            code = main(argv)
        except SystemExit as exc:  # argparse refuses an option while parsing
            code = exc.code
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    seconds = time.perf_counter() - start
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert code == 2, (what, err)
    assert len(lines) == 1 and "Traceback" not in err, (what, err)
    assert "must be" in lines[0] or "at most" in lines[0] or "out of range" in lines[0], lines[0]
    assert seconds < 5, (what, seconds)
    assert peak < 64 * MIB, (what, peak)
    assert not (tmp_path / "out").exists()


def _property(capsys, tmp_path_factory, case):
    _check_refused(capsys, tmp_path_factory.mktemp("case"), case)


_SETTINGS = dict(deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])


@settings(max_examples=15, **_SETTINGS)
@given(case=_oversized_case())
def test_oversized_values_are_refused_in_one_line(capsys, tmp_path_factory, no_work, case):
    _property(capsys, tmp_path_factory, case)


@pytest.mark.slow
@settings(max_examples=200, **_SETTINGS)
@given(case=_oversized_case())
def test_oversized_values_are_refused_in_one_line_many(capsys, tmp_path_factory, no_work, case):
    _property(capsys, tmp_path_factory, case)
