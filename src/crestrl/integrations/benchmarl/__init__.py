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

import numpy as np
from pettingzoo.utils.wrappers import BaseParallelWrapper

from crestrl.config import Config, load_config
from crestrl.errors import ConfigError, shown

if TYPE_CHECKING:
    from crestrl.envs import CellsParallelEnv

__all__ = [
    "CONFIG_DIR",
    "ENV_NAME",
    "TASKS",
    "ProgressReward",
    "TaskConfig",
    "crestrl_config",
    "decisions_per_episode",
    "group_map",
    "make_experiment",
    "make_parallel_env",
    "make_torchrl_env",
    "policy_function",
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


def policy_function(experiment: Any) -> Any:
    """A BenchMARL experiment's policy as a NumPy function, for crestrl's own evaluation:
    ``{group: (B, n, D) observations}`` (as :class:`~crestrl.envs.BatchEnv` gives them, ``n``
    the group's agents) to ``{group: (B, n, A) actions}``, deterministic (each distribution's
    deterministic sample, no exploration noise: what BenchMARL evaluates with)."""
    from crestrl.integrations.benchmarl._tasks import policy_function as make

    return make(experiment)


@dataclass
class TaskConfig:
    """The keys of a crestrl task's YAML file, checked when a task is made.

    ``scenario`` is a bundled scenario name or a TOML path; ``max_steps`` caps an episode in
    world steps (the scenarios' own caps are 10,000 and 6,000; the YAML files take the 600
    that crestrl's trainer and the baselines train with); ``action`` is ``'direction'`` (a
    2-D vector, no wrap) or ``'angle'`` (the paper's psi = pi (a + 1)); ``action_repeat``
    holds each decision for that many world steps, rewards summed (1 is the paper);
    ``keep_arrived`` keeps arrived agents live until the episode ends (reward 0, observation
    held) instead of masking them; ``reward_scale`` multiplies the paper's reward (1 is the
    paper); ``progress_reward`` k > 0 adds k times the progress of a decision to its reward
    (:class:`ProgressReward`; 0, the default, is the paper's reward);
    ``overrides`` are further ``section.key=value`` strings, as ``crestrl --set``. The values
    themselves are checked like any crestrl config.
    """

    scenario: str
    max_steps: int
    action: str
    action_repeat: int
    keep_arrived: bool = False
    reward_scale: float = 1.0
    progress_reward: float = 0.0
    overrides: list[str] = field(default_factory=list)

    def __post_init__(self) -> None:
        kinds: dict[str, tuple[type | tuple[type, ...], str]] = {
            "scenario": (str, "a string"),
            "max_steps": (int, "an integer"),
            "action": (str, "a string"),
            "action_repeat": (int, "an integer"),
            "keep_arrived": (bool, "true or false"),
            "reward_scale": ((int, float), "a number"),
            "progress_reward": ((int, float), "a number"),
            "overrides": ((list, tuple), "a list of strings"),
        }
        for name, (kind, what) in kinds.items():
            value = getattr(self, name)
            wrong = not isinstance(value, kind) or (isinstance(value, bool) and kind is int)
            if name == "overrides" and not wrong:
                wrong = not all(isinstance(o, str) for o in value)
            if wrong:
                raise ConfigError(f"crestrl task key {name!r} must be {what}, got {shown(value)}")
        if not (math.isfinite(self.progress_reward) and self.progress_reward >= 0):
            raise ConfigError(
                "crestrl task key 'progress_reward' must be a finite number >= 0, got "
                f"{shown(self.progress_reward)}"
            )
        self.progress_reward = float(self.progress_reward)
        if not (math.isfinite(self.reward_scale) and self.reward_scale > 0):
            raise ConfigError(
                "crestrl task key 'reward_scale' must be a finite number > 0, got "
                f"{shown(self.reward_scale)}"
            )
        self.reward_scale = float(self.reward_scale)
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
) -> CellsParallelEnv | ProgressReward:
    """The PettingZoo env of a task (:func:`crestrl.envs.parallel_env`), inside
    :class:`ProgressReward` when the task's ``progress_reward`` is above 0 or its
    ``reward_scale`` is not 1."""
    from crestrl.envs import parallel_env

    c = _as_task_config(config)
    env = parallel_env(crestrl_config(c), render_mode=render_mode, keep_arrived=c.keep_arrived)
    if c.progress_reward == 0 and c.reward_scale == 1:
        return env
    return ProgressReward(env, c.progress_reward, scale=c.reward_scale)


class ProgressReward(BaseParallelWrapper):
    """A crestrl PettingZoo env whose rewards also pay for progress towards the placodes:
    each decision's reward is ``scale r + k (g_before - g_after)`` for a live agent whose
    paper reward is r (``scale`` 1 by default), where g is the
    distance from the cell's centre to arrival (to the nearest placode's centre, less the
    contact distance at which a cell arrives; 0 once it has arrived), in box units.

    Not the paper's reward: a shaping term for learners the paper's sparse one leaves
    without a cue (the step reward is the same everywhere until a cell arrives). Summed over
    an episode it adds ``k (g_start - g_end)``, k times the distance the cell closed.
    """

    def __init__(self, env: CellsParallelEnv, k: float, *, scale: float = 1.0) -> None:
        super().__init__(env)
        self.k = float(k)
        self.scale = float(scale)
        self._gap = np.zeros(0)

    def _gaps(self) -> np.ndarray:
        world = self.env.world
        nc = world.n_cells
        p = world.positions[0, :nc]
        d = np.hypot(*(p[:, None, :] - world.placode_positions[None, :, :]).transpose(2, 0, 1))
        reach = (world.diameters[:nc] + self.env.config.placodes.diameter) / 2
        gap = np.maximum(d.min(axis=1) - reach, 0.0)
        return np.where(world.arrival_step[0] >= 0, 0.0, gap)

    def reset(self, seed: int | None = None, options: dict[str, Any] | None = None) -> Any:
        out = self.env.reset(seed=seed, options=options)
        self._gap = self._gaps()
        return out

    def step(self, actions: dict[str, Any]) -> Any:
        obs, rewards, terminations, truncations, infos = self.env.step(actions)
        gap = self._gaps()
        index = {a: i for i, a in enumerate(self.env.possible_agents)}
        for name in rewards:
            i = index[name]
            rewards[name] = self.scale * rewards[name] + self.k * float(self._gap[i] - gap[i])
        self._gap = gap
        return obs, rewards, terminations, truncations, infos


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
    algorithm_keys: Mapping[str, Any] | None = None,
    policy_model: Mapping[str, Any] | None = None,
    **experiment_keys: Any,
) -> Any:
    """A BenchMARL ``Experiment`` of a task: ``algorithm`` by its BenchMARL name (``mappo``,
    ``ippo``, ``maddpg``, ...; its YAML defaults), BenchMARL's MLP for policy and critic,
    BenchMARL's ``base_experiment`` keys updated from ``experiment_keys`` (e.g.
    ``max_n_frames``, ``save_folder``, ``loggers``), the task's keys from ``task_keys`` and
    ``ArrivalCallback`` (``arrived_fraction`` in the
    marl-eval JSON) before ``callbacks``. ``algorithm_keys`` update the algorithm's YAML
    defaults (e.g. ``entropy_coef``), ``policy_model`` the policy's ``MlpConfig`` (e.g.
    ``num_cells=[64, 128, 64]``, ``activation_class=torch.nn.ReLU``; the critic keeps
    BenchMARL's). Devices default to the CPU, the loggers to none (the JSON file is still
    written)."""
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
    algorithm_config = algorithm_config_registry[algorithm].get_from_yaml()
    model_config = MlpConfig.get_from_yaml()
    for what, target, changes in (
        ("algorithm", algorithm_config, algorithm_keys),
        ("policy model", model_config, policy_model),
    ):
        for key, value in (changes or {}).items():
            if not hasattr(target, key):
                known = ", ".join(f.name for f in fields(target))
                raise ConfigError(
                    f"unknown BenchMARL {what} key {shown(key, bare=True)}; its keys are {known}"
                )
            setattr(target, key, value)
    return Experiment(
        task=task(name, task_keys),
        algorithm_config=algorithm_config,
        model_config=model_config,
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
