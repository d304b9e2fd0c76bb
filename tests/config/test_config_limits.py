"""Limits before work (issue 31): every count, size and shape of a config has a maximum, and
a config file is refused by its size and its nesting before it can cost memory or time."""

from __future__ import annotations

import dataclasses
import tomllib
import typing

import pytest

import crestrl.config as config_module
from crestrl.config import (
    MAX_CONFIG_BYTES,
    MAX_HIDDEN_WIDTH,
    MAX_LIST_LENGTH,
    MAX_SEED,
    Config,
    DDPGConfig,
    bundled_scenarios,
    load_config,
)
from crestrl.errors import ConfigError, escaped, shown


def _fields(cls: type = Config, prefix: str = "") -> list[tuple[str, typing.Any, dict]]:
    out = []
    hints = typing.get_type_hints(cls)
    for f in dataclasses.fields(cls):
        tp = hints[f.name]
        if dataclasses.is_dataclass(tp) and isinstance(tp, type):
            out += _fields(tp, f"{prefix}{f.name}.")
        else:
            out.append((f"{prefix}{f.name}", tp, dict(f.metadata)))
    return out


def _refused(overrides: list[str]) -> str:
    with pytest.raises(ConfigError) as info:
        load_config("single_leader", overrides)
    msg = str(info.value)
    assert "\n" not in msg and len(msg) < 400, msg
    return msg


def test_every_integer_field_has_a_maximum_its_default_keeps():
    for key, tp, meta in _fields():
        if tp is int:
            assert "max" in meta, f"{key} has no maximum"
    for name in bundled_scenarios():  # the limits leave every bundled scenario loadable
        load_config(name)


def test_placode_count_above_its_maximum_is_refused():
    msg = _refused(["placodes.layout=top_row", "placodes.count=100000000"])
    assert msg == "single_leader: placodes.count = 100000000 is out of range; it must be <= 5000"


def test_seed_beyond_signed_64_bit_is_refused():
    msg = _refused([f"seed={2**64}"])
    assert f"it must be <= {MAX_SEED}" in msg
    # The largest seed allowed still writes a config.toml that TOML reads back.
    cfg = load_config("single_leader", [f"seed={MAX_SEED}"])
    assert tomllib.loads(cfg.to_toml())["seed"] == MAX_SEED


def test_a_list_longer_than_the_limit_is_refused_before_its_entries_are_read():
    n = MAX_LIST_LENGTH + 1
    msg = _refused(["start.positions=[" + "[1,1]," * n + "]"])
    assert msg == (
        f"single_leader: start.positions has {n} entries; at most {MAX_LIST_LENGTH} (a config list)"
    )


@pytest.mark.parametrize(
    ("hidden", "fragment"),
    [
        ("[100000]", f"has a layer of 100000 units; at most {MAX_HIDDEN_WIDTH}"),
        ("[" + "8," * 17 + "]", "hidden has 17 layers; at most 16"),
        ("[4096,4096]", "parameters; at most 10000000"),
    ],
)
def test_network_shapes_have_limits(hidden, fragment):
    assert fragment in _refused([f"leader_agent.hidden={hidden}"])
    with pytest.raises(ConfigError, match="at most"):
        DDPGConfig(hidden=tuple(tomllib.loads(f"v = {hidden}")["v"]))


def test_a_config_file_over_the_size_limit_is_refused_before_parsing(tmp_path, monkeypatch):
    big = tmp_path / "big.toml"
    big.write_text("# " + "x" * MAX_CONFIG_BYTES + "\n")

    def parsed(*args, **kwargs):
        raise AssertionError("the file was parsed")

    monkeypatch.setattr(config_module.tomllib, "loads", parsed)
    with pytest.raises(ConfigError) as info:
        load_config(big)
    assert (
        str(info.value)
        == f"config file {str(big)!r} is 1 MiB; at most 1 MiB (a scenario is a few KB)"
    )


@pytest.mark.parametrize("depth", [500, 100_000])
def test_deeply_nested_arrays_are_refused_in_one_line(tmp_path, depth):
    path = tmp_path / "deep.toml"
    path.write_text("seed = " + "[" * depth + "]" * depth + "\n")
    with pytest.raises(ConfigError) as info:
        load_config(path)
    assert str(info.value) == f"{path}: not valid TOML (arrays or tables nested too deeply)"
    with pytest.raises(ConfigError, match="arrays nested too deeply"):
        load_config("single_leader", ["seed=" + "[" * depth + "]" * depth])


def test_an_integer_too_long_to_convert_is_refused_in_one_line(tmp_path):
    path = tmp_path / "long.toml"
    path.write_text("seed = 1" + "0" * 5000 + "\n")
    with pytest.raises(ConfigError, match="not valid TOML"):
        load_config(path)
    with pytest.raises(ConfigError, match="--set value"):
        load_config("single_leader", ["seed=1" + "0" * 5000])


def test_unknown_keys_are_echoed_escaped():
    key = "leaders.c\x1b]0;owned\x07ount"
    msg = _refused([f"{key}=1"])
    assert "\x1b" not in msg and "\x07" not in msg
    assert "unknown key leaders.c\\x1b]0;owned\\x07ount in section [leaders]" in msg
    msg = _refused(["\x1b[2J=1"])
    assert msg.startswith("single_leader: unknown key \\x1b[2J in the top level")


def test_shown_escapes_and_cuts():
    assert escaped("a\nb\x1b[31m\u202e") == "a\\nb\\x1b[31m\\u202e"
    assert shown("x" * 500).endswith("...") and len(shown("x" * 500)) == 80
    assert shown("key", bare=True) == "key" and shown("key") == "'key'"
    deep: list = []
    for _ in range(100_000):
        deep = [deep]
    assert "too large to show" in shown(deep)
