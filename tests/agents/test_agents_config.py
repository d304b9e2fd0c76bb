"""DDPGConfig: the paper's defaults, limits, and the torch-free package import."""

import dataclasses
import subprocess
import sys
import typing

import pytest

from crestrl.config import DDPGConfig
from crestrl.errors import ConfigError


def test_defaults_are_the_papers_values():
    c = DDPGConfig()
    assert c.hidden == (64, 128, 64)
    assert c.action == "angle"
    assert (c.actor_lr, c.critic_lr) == (1e-4, 1e-4)
    assert c.target_rate == 0.1
    assert c.gamma == 1.0
    assert (c.noise, c.ou_theta, c.ou_sigma) == ("ou", 0.15, 0.2)
    assert (c.memory_size, c.batch_size, c.updates_per_step) == (10000, 64, 1)
    assert c.learning_starts == c.memory_size  # paper: training starts when the memory is full
    assert c.sigma_decay_steps == 0


def test_every_field_is_documented_and_of_a_loader_type():
    hints = typing.get_type_hints(DDPGConfig)
    for f in dataclasses.fields(DDPGConfig):
        assert len(f.metadata["doc"]) > 20, f.name
        tp = hints[f.name]
        origin = typing.get_origin(tp)
        assert tp in (int, float, bool, str) or origin in (typing.Literal, tuple), f.name


@pytest.mark.parametrize(
    "kwargs",
    [
        {"target_rate": 0.0},
        {"target_rate": 1.5},
        {"gamma": -0.1},
        {"batch_size": 0},
        {"hidden": (64, 0)},
        {"learning_starts": 20000},
        {"ou_theta": 0.5, "ou_dt": 3.0},
        {"action": "box"},
    ],
)
def test_bad_values_raise_config_error(kwargs):
    with pytest.raises(ConfigError):
        DDPGConfig(**kwargs)


def test_package_import_does_not_import_torch():
    code = (
        "import sys; import crestrl.agents; from crestrl.agents import DDPGConfig; "
        "DDPGConfig(); print('torch' in sys.modules)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


def test_lazy_names_cover_all():
    import crestrl.agents as agents

    assert set(agents.__all__) == {*agents._WHERE, "DDPGConfig"}
    assert agents.DDPG.__name__ == "DDPG"


@pytest.mark.parametrize(
    ("key", "value"), [("gamma", -0.1), ("batch_size", 0), ("action", "box"), ("noise", "pink")]
)
def test_direct_construction_refuses_as_the_loader_does(key, value):
    from crestrl.config import load_config

    with pytest.raises(ConfigError) as direct:
        DDPGConfig(**{key: value})
    with pytest.raises(ConfigError) as loaded:
        load_config("single_leader_paper", [f"leader_agent.{key}={value}"])
    assert str(loaded.value).endswith(f"leader_agent.{direct.value}")
