"""Config loading and validation: every refusal names the key, the value and what is allowed."""

import pytest

from crestrl.config import Config, bundled_scenarios, load_config, resolve_config
from crestrl.errors import ConfigError


def test_bundled_scenarios_load():
    names = bundled_scenarios()
    assert {"single_leader", "leaders_cil", "leaders_coa", "leaders_followers"} <= set(names)
    for name in names:
        cfg = load_config(name)
        assert isinstance(cfg, Config)
        assert cfg.scenario.name == name


def test_defaults_are_the_recommended_ones(single_leader):
    p = single_leader.physics
    assert (p.dt, p.mass, p.tau, p.force_gain) == (0.1, 1.0, 0.5, 0.4)
    assert (p.repulsion_strength, p.repulsion_length, p.contact_mass) == (100.0, 0.08, 80.0)
    assert single_leader.grid.spacing == 0.1
    assert single_leader.c3a_substeps == 100
    assert single_leader.episode.max_steps == 10000


def test_top_row_placodes():
    cfg = load_config("leaders_followers")
    pos = cfg.placode_positions()
    assert len(pos) == 20
    assert all(y == pytest.approx(9.75) for _, y in pos)
    assert pos[0][0] == pytest.approx(0.25) and pos[-1][0] == pytest.approx(9.75)


def test_overrides_are_validated_like_the_file():
    cfg = load_config("single_leader", ["arrival.rule=chain", "physics.tau=0.25", "seed=5"])
    assert cfg.arrival.rule == "chain" and cfg.physics.tau == 0.25 and cfg.seed == 5


@pytest.mark.parametrize(
    ("overrides", "fragments"),
    [
        (["physics.taux=1"], ["physics.taux", "allowed", "tau"]),
        (["nosuch.key=1"], ["nosuch", "allowed"]),
        (["physics.tau=fast"], ["physics.tau", "'fast'", "number"]),
        (["physics.tau=-1"], ["physics.tau", "-1", "> 0"]),
        (["leaders.count=1.5"], ["leaders.count", "integer"]),
        (["arrival.rule=bounce"], ["arrival.rule", "'bounce'", "'remove'", "'chain'"]),
        (["c3a.enabled=true", "c3a.dt=0.004", "physics.dt=0.1"], ["c3a", "0.4", "0.25"]),
        (["sdf1.dt=0.003"], ["sdf1", "0.3", "limit"]),
        (["leaders.w_local=0.3"], ["leaders.w_local", "c3a.enabled"]),
        (
            ["start.layout=explicit", "start.positions=[[1.0, 1.0]]", "leaders.count=2"],
            ["start.positions", "2"],
        ),
        (
            [
                "start.layout=explicit",
                "leaders.count=2",
                "start.positions=[[1.0, 1.0], [1.2, 1.0]]",
            ],
            ["overlap", "0.2"],
        ),
        (["start.layout=explicit", "start.positions=[[5.2, 5.0]]"], ["touches placode"]),
        (["start.layout=explicit", "start.positions=[[0.1, 5.0]]"], ["inside the box"]),
        (["physics.dt=0.1005"], ["whole number"]),
    ],
)
def test_bad_values_are_refused_with_one_clear_line(overrides, fragments):
    with pytest.raises(ConfigError) as info:
        load_config("single_leader", overrides)
    msg = str(info.value)
    assert "\n" not in msg
    for frag in fragments:
        assert frag in msg, (frag, msg)


def test_unknown_scenario_lists_the_bundled_ones():
    with pytest.raises(ConfigError, match="single_leader"):
        load_config("no_such_scenario")


def test_resolved_config_round_trips_through_toml(tmp_path):
    cfg = load_config("leaders_followers", ["seed=11"])
    path = tmp_path / "c.toml"
    path.write_text(cfg.to_toml())
    assert load_config(path) == cfg
    assert resolve_config(cfg.to_dict()) == cfg


def test_malformed_toml(tmp_path):
    path = tmp_path / "bad.toml"
    path.write_text("[physics\ntau = 1\n")
    with pytest.raises(ConfigError, match="not valid TOML"):
        load_config(path)


def test_episode_max_steps_is_checked_like_every_limit():
    with pytest.raises(
        ConfigError, match=r"episode.max_steps = 0 is out of range; it must be >= 1"
    ):
        load_config("single_leader", ["episode.max_steps=0"])


def test_open_choice_keys_default_to_today_and_derive_what_they_say():
    from crestrl.config import load_config

    cfg = load_config("leaders_followers")
    assert cfg.followers.per_leader == 0.0 and cfg.followers.count == 15
    assert cfg.start.region_height == 0.0 and cfg.start.region == (2.5, 7.5, 0.5, 3.5)
    assert cfg.c3a.leader_source_factor == cfg.c3a.follower_source_factor == 1.0
    assert cfg.leaders.force_law == cfg.followers.force_law == "physics"
    assert cfg.arrival.chain_max_distance == 0.0
    more = load_config("leaders_followers", ["followers.per_leader=2.5", "start.region_height=6"])
    assert more.followers.count == 13  # 2.5 x 5 = 12.5, rounded half up
    assert more.start.region == (2.5, 7.5, 0.5, 6.5)
    again = load_config(_toml_file(more))
    assert again == more


def _toml_file(cfg):
    import tempfile
    from pathlib import Path

    path = Path(tempfile.mkdtemp()) / "c.toml"
    path.write_text(cfg.to_toml())
    return path


@pytest.mark.parametrize(
    ("item", "message"),
    [
        ("followers.per_leader=1001", "followers.per_leader = 1001.0 is out of range"),
        ("start.region_height=9.6", "start.region_height = 9.6 is out of range"),
        ("c3a.follower_source_factor=-0.1", "c3a.follower_source_factor = -0.1 is out of range"),
        ("arrival.chain_max_distance=-1", "arrival.chain_max_distance = -1.0 is out of range"),
        ("followers.cue_mix=both", "followers.cue_mix = 'both' is not allowed"),
    ],
)
def test_open_choice_keys_refuse_bad_values(item, message):
    from crestrl.config import load_config

    with pytest.raises(ConfigError, match=message.replace("(", r"\(")):
        load_config("leaders_followers", [item])


def test_region_height_is_refused_where_the_layout_ignores_it():
    """leaders_coa starts its cells uniformly over the box, so a region height would do
    nothing: refused in one line, as a map over it would vary a dead axis."""
    from crestrl.config import load_config

    with pytest.raises(ConfigError, match=r"acts only with start\.layout = 'region'.*'uniform'"):
        load_config("leaders_coa", ["start.region_height=3"])
    assert load_config("leaders_coa", ["start.region_height=0"]).start.region_height == 0
    region = load_config("leaders_coa", ["start.layout=region", "start.region_height=3"])
    assert region.start.region == (0.0, 10.0, 0.0, 3.0)
