"""crestrl's multi-cell scenarios as BenchMARL tasks (the optional ``benchmarl`` extra).

Three tasks, one per scenario of :data:`TASKS`: ``leaders_coa`` (paper 3.2, ten leaders with
CIL and C3a co-attraction), ``leaders_followers`` (paper 3.3, five leaders and fifteen
followers, the paper's follower rule: followers sense the C3a of every other cell) and
``leaders_followers_leader_c3a`` (the declared option where followers sense leader-made C3a
only). Each is the PettingZoo env of :func:`crestrl.envs.parallel_env` seen through TorchRL's
``PettingZooWrapper``:

* **groups**: one per cell type, named as crestrl names them everywhere
  (:func:`crestrl.envs.task.feature_groups`): ``leader`` (``leader_0..``) and ``follower``
  (``follower_0..``), each with its own observation width and, in BenchMARL, its own policy;
* **arrived cells**: an agent whose cell arrives gets ``(group, "terminated")`` on its arrival
  step, with its last reward; from the next step on its ``(group, "mask")`` entry is False
  and its done keys stay True (reward 0, observation zeros). The episode (root ``done``) ends
  when every agent is done (``done_on_any=False``): all arrived, or ``max_steps`` reached.
  ``keep_arrived: true`` instead keeps arrived agents live (reward 0, their arrival
  observation held) until the episode ends, crestrl's black death;
* **rewards**: the env's own, the paper's R = w_l R_local + (1 - w_l) R_step per cell
  (leaders w_l = 0.3, followers 1), summed over the ``action_repeat`` world steps a decision
  is held for;
* **frames**: one BenchMARL frame is one decision of every live agent, ``action_repeat``
  world steps.

The task keys (:class:`TaskConfig`) live in BenchMARL's YAML form under :data:`CONFIG_DIR`
(``task/crestrl/<task>.yaml``). With the extra installed::

    from benchmarl.algorithms import MappoConfig
    from benchmarl.experiment import Experiment, ExperimentConfig
    from benchmarl.models import MlpConfig
    from crestrl.integrations.benchmarl import task

    Experiment(
        task=task("leaders_coa"),            # or task("leaders_coa", max_steps=300)
        algorithm_config=MappoConfig.get_from_yaml(),
        model_config=MlpConfig.get_from_yaml(),
        seed=0,
        config=ExperimentConfig.get_from_yaml(),
    ).run()

or BenchMARL's own command line, after :func:`register`:
``python -m crestrl.integrations.benchmarl algorithm=mappo task=crestrl/leaders_coa``.
``CrestrlTask`` (the task enum), ``CrestrlClass`` (its ``TaskClass``) and ``ArrivalCallback``
(the fraction of cells that arrived, added to every evaluation of BenchMARL's marl-eval JSON)
are importable from this module too; they, and BenchMARL, load on first use, so this module
imports without the extra.
"""

from __future__ import annotations

import importlib
import math
from collections.abc import Mapping
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path
from typing import TYPE_CHECKING, Any

from crestrl.config import Config, load_config
from crestrl.errors import ConfigError, shown

if TYPE_CHECKING:
    from crestrl.envs import CellsParallelEnv

__all__ = [
    "CONFIG_DIR",
    "ENV_NAME",
    "TASKS",
    "TaskConfig",
    "crestrl_config",
    "decisions_per_episode",
    "group_map",
    "make_experiment",
    "make_parallel_env",
    "make_torchrl_env",
    "read_task_config",
    "register",
    "task",
    "task_config_path",
]

#: The BenchMARL environment name of crestrl's tasks (``task=crestrl/<task>``).
ENV_NAME = "crestrl"

#: The tasks, each named after the crestrl scenario it runs.
TASKS = ("leaders_coa", "leaders_followers", "leaders_followers_leader_c3a")

#: BenchMARL's config tree for crestrl: ``task/crestrl/<task>.yaml`` (a Hydra search path).
CONFIG_DIR = Path(__file__).resolve().parent / "conf"

_LAZY = ("CrestrlTask", "CrestrlClass", "ArrivalCallback")


@dataclass
class TaskConfig:
    """The keys of a crestrl task's YAML file, checked when a task is made.

    ``scenario`` is a bundled scenario name or a TOML path; ``max_steps`` caps an episode in
    world steps (the scenarios' own caps are 10,000 and 6,000; the YAML files take the 600
    that crestrl's trainer and the baselines train with); ``action`` is ``'direction'`` (a
    2-D vector, no wrap) or ``'angle'`` (the paper's psi = pi (a + 1)); ``action_repeat``
    holds each decision for that many world steps, rewards summed (1 is the paper);
    ``keep_arrived`` keeps arrived agents live until the episode ends (reward 0, observation
    held) instead of masking them; ``overrides`` are further ``section.key=value`` strings, as
    ``crestrl --set``. The values themselves are checked like any crestrl config.
    """

    scenario: str
    max_steps: int
    action: str
    action_repeat: int
    keep_arrived: bool = False
    overrides: list[str] = field(default_factory=list)

    def __post_init__(self) -> None:
        kinds: dict[str, tuple[type | tuple[type, ...], str]] = {
            "scenario": (str, "a string"),
            "max_steps": (int, "an integer"),
            "action": (str, "a string"),
            "action_repeat": (int, "an integer"),
            "keep_arrived": (bool, "true or false"),
            "overrides": ((list, tuple), "a list of strings"),
        }
        for name, (kind, what) in kinds.items():
            value = getattr(self, name)
            wrong = not isinstance(value, kind) or (isinstance(value, bool) and kind is int)
            if name == "overrides" and not wrong:
                wrong = not all(isinstance(o, str) for o in value)
            if wrong:
                raise ConfigError(f"crestrl task key {name!r} must be {what}, got {shown(value)}")
        self.overrides = list(self.overrides)

    @classmethod
    def keys(cls) -> tuple[str, ...]:
        """The key names, in the order of the YAML files."""
        return tuple(f.name for f in fields(cls))


def _as_task_config(config: TaskConfig | Mapping[str, Any]) -> TaskConfig:
    if isinstance(config, TaskConfig):
        return config
    unknown = sorted(set(config) - set(TaskConfig.keys()))
    if unknown:
        raise ConfigError(
            f"unknown crestrl task key {shown(unknown[0])}; the keys are "
            f"{', '.join(TaskConfig.keys())}"
        )
    return TaskConfig(**dict(config))


def task_config_path(name: str) -> Path:
    """The YAML file of a task of :data:`TASKS`."""
    if name not in TASKS:
        raise ConfigError(f"unknown crestrl task {shown(name)}; the tasks are {', '.join(TASKS)}")
    return CONFIG_DIR / "task" / ENV_NAME / f"{name}.yaml"


def read_task_config(source: str | Path) -> TaskConfig:
    """A task's keys from its YAML file: a name of :data:`TASKS` or a path. BenchMARL's
    ``defaults`` list (the Hydra schema) is not a key and is dropped, as BenchMARL does."""
    import yaml  # PyYAML, a requirement of BenchMARL's Hydra

    path = task_config_path(str(source)) if str(source) in TASKS else Path(source)
    raw = yaml.safe_load(path.read_text(encoding="utf-8")) or {}
    if not isinstance(raw, dict):
        raise ConfigError(f"{path}: a crestrl task file is a mapping of keys")
    raw.pop("defaults", None)
    return _as_task_config(raw)


def crestrl_config(config: TaskConfig | Mapping[str, Any]) -> Config:
    """The validated crestrl :class:`~crestrl.config.Config` a task's keys describe."""
    c = _as_task_config(config)
    shortcuts = [
        f"episode.max_steps={c.max_steps}",
        f"env.action={c.action}",
        f"env.action_repeat={c.action_repeat}",
    ]
    return load_config(c.scenario, [*c.overrides, *shortcuts])


def decisions_per_episode(config: TaskConfig | Mapping[str, Any]) -> int:
    """Env steps (decisions) of the longest episode: ``max_steps / action_repeat``, rounded
    up; BenchMARL's cap on an evaluation rollout."""
    cfg = crestrl_config(config)
    return math.ceil(cfg.episode.max_steps / cfg.env.action_repeat)


def make_parallel_env(
    config: TaskConfig | Mapping[str, Any], render_mode: str | None = None
) -> CellsParallelEnv:
    """The PettingZoo env of a task (:func:`crestrl.envs.parallel_env`)."""
    from crestrl.envs import parallel_env

    keep = _as_task_config(config).keep_arrived
    return parallel_env(crestrl_config(config), render_mode=render_mode, keep_arrived=keep)


def group_map(env: CellsParallelEnv) -> dict[str, list[str]]:
    """``{group: agent names}``: one group per cell type, ``leader`` then ``follower``."""
    return {g.name: list(env.possible_agents[g.start : g.stop]) for g in env.groups}


def make_torchrl_env(
    config: TaskConfig | Mapping[str, Any], seed: int | None = None, device: Any = "cpu"
) -> Any:
    """The task's env as TorchRL's ``PettingZooWrapper`` (needs torchrl): the groups of
    :func:`group_map`, a ``mask`` per group (``use_mask=True``), and an episode that ends
    when every agent is done (``done_on_any=False``). ``seed`` is the root seed of its
    episodes (crestrl's ``reset(seed=...)``)."""
    from torchrl.envs.libs.pettingzoo import PettingZooWrapper

    env = make_parallel_env(config)
    return PettingZooWrapper(
        env=env,
        group_map=group_map(env),
        use_mask=True,
        done_on_any=False,
        seed=seed,
        device=device,
    )


def task(name: str, config: Mapping[str, Any] | None = None, **keys: Any) -> Any:
    """The BenchMARL ``TaskClass`` of a task of :data:`TASKS`, ready for an ``Experiment``:
    its YAML keys, updated from ``config`` and then ``keys`` (e.g. ``max_steps=300``), and
    checked by building the crestrl config once."""
    from crestrl.integrations.benchmarl._tasks import CrestrlTask

    merged = asdict(read_task_config(name))
    merged.update(config or {})
    merged.update(keys)
    crestrl_config(merged)
    return CrestrlTask.__members__[name.upper()].get_task(config=asdict(_as_task_config(merged)))


def make_experiment(
    name: str,
    algorithm: str = "mappo",
    seed: int = 0,
    *,
    task_keys: Mapping[str, Any] | None = None,
    callbacks: list[Any] | None = None,
    **experiment_keys: Any,
) -> Any:
    """A BenchMARL ``Experiment`` of a task: ``algorithm`` by its BenchMARL name (``mappo``,
    ``ippo``, ``maddpg``, ...; its YAML defaults), BenchMARL's MLP for policy and critic,
    BenchMARL's ``base_experiment`` keys updated from ``experiment_keys`` (e.g.
    ``max_n_frames``, ``save_folder``, ``loggers``), the task's keys from ``task_keys`` and
    ``ArrivalCallback`` (``arrived_fraction`` in the
    marl-eval JSON) before ``callbacks``. Devices default to the CPU, the loggers to none
    (the JSON file is still written)."""
    from benchmarl.algorithms import algorithm_config_registry
    from benchmarl.experiment import Experiment, ExperimentConfig
    from benchmarl.models import MlpConfig

    from crestrl.integrations.benchmarl._tasks import ArrivalCallback

    if algorithm not in algorithm_config_registry:
        raise ConfigError(
            f"unknown BenchMARL algorithm {shown(algorithm)}; choose one of "
            f"{', '.join(algorithm_config_registry)}"
        )
    config = ExperimentConfig.get_from_yaml()
    devices = {"sampling_device": "cpu", "train_device": "cpu", "buffer_device": "cpu"}
    keys: dict[str, Any] = {**devices, "loggers": [], "render": False, **experiment_keys}
    for key, value in keys.items():
        if not hasattr(config, key):
            raise ConfigError(f"unknown BenchMARL experiment key {shown(key, bare=True)}")
        setattr(config, key, value)
    if config.save_folder is not None:
        Path(config.save_folder).mkdir(parents=True, exist_ok=True)
        config.save_folder = str(Path(config.save_folder).resolve())
    return Experiment(
        task=task(name, task_keys),
        algorithm_config=algorithm_config_registry[algorithm].get_from_yaml(),
        model_config=MlpConfig.get_from_yaml(),
        critic_model_config=MlpConfig.get_from_yaml(),
        seed=seed,
        config=config,
        callbacks=[ArrivalCallback(), *(callbacks or [])],
    )


def register() -> Any:
    """Make BenchMARL's Hydra know crestrl's tasks (``task=crestrl/<task>``): adds them to
    ``benchmarl.environments.task_config_registry`` and their :class:`TaskConfig` schema to
    Hydra's config store as ``crestrl_<task>_config`` (the ``defaults`` of each YAML file).
    The YAML files must also be on Hydra's search path (:data:`CONFIG_DIR`). Returns the
    task enum; calling it again changes nothing."""
    from crestrl.integrations.benchmarl._tasks import register_tasks

    return register_tasks()


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        return getattr(importlib.import_module("crestrl.integrations.benchmarl._tasks"), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
