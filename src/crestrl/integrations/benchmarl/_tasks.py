"""BenchMARL's classes for crestrl's tasks. This module imports BenchMARL (and TorchRL), so
only :mod:`crestrl.integrations.benchmarl` loads it, on first use; its names are documented
there."""

from __future__ import annotations

import dataclasses
import itertools
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np
import torch
from benchmarl.environments import task_config_registry
from benchmarl.environments.common import Task, TaskClass
from benchmarl.experiment.callback import Callback
from tensordict import TensorDict, TensorDictBase
from torchrl.data import Composite
from torchrl.envs import EnvBase

from crestrl.integrations import benchmarl as api
from crestrl.seeding import derived_seed

# derived_seed key of the k-th env a task builds (crestrl's own trainer uses 0.., 99, 1000..)
ENV_SEED_KEY = 2000


def _only(spec: Composite, groups: list[str], key: str) -> Composite:
    """The part of an observation spec under ``(group, key)`` for every group."""
    out = Composite(device=spec.device)
    for group in groups:
        if key in spec[group].keys():
            out[group] = Composite(
                {key: spec[group, key].clone()}, shape=spec[group].shape, device=spec.device
            )
    return out


class CrestrlClass(TaskClass):
    """A crestrl task for BenchMARL: its :class:`~crestrl.integrations.benchmarl.TaskConfig`
    keys in ``config``, its env from :func:`~crestrl.integrations.benchmarl.make_torchrl_env`.

    The k-th env it builds (BenchMARL's evaluation env, then the training envs of its serial
    batch) gets root seed ``derived_seed(seed, 2000, k)``, so the envs of one batch start
    different episodes and two experiment seeds share no starts.
    """

    def get_env_fun(
        self,
        num_envs: int,
        continuous_actions: bool,
        seed: int | None,
        device: Any,
    ) -> Callable[[], EnvBase]:
        del num_envs, continuous_actions  # not vectorised: BenchMARL batches it serially
        config = dict(self.config)
        built = itertools.count()

        def make() -> EnvBase:
            k = next(built)
            root = None if seed is None else derived_seed(seed, ENV_SEED_KEY, k)
            env: EnvBase = api.make_torchrl_env(config, seed=root, device=device)
            return env

        return make

    def supports_continuous_actions(self) -> bool:
        return True

    def supports_discrete_actions(self) -> bool:
        return False

    def has_render(self, env: EnvBase) -> bool:
        # crestrl draws its own episodes (crestrl render, crestrl view); BenchMARL's videos
        # would go through torchvision, whose PyPI wheel needs a CUDA build of torch.
        return False

    def max_steps(self, env: EnvBase) -> int:
        return api.decisions_per_episode(self.config)

    def group_map(self, env: EnvBase) -> dict[str, list[str]]:
        groups: dict[str, list[str]] = env.group_map
        return groups

    def observation_spec(self, env: EnvBase) -> Composite:
        return _only(env.observation_spec, list(self.group_map(env)), "observation")

    def info_spec(self, env: EnvBase) -> Composite | None:
        return _only(env.observation_spec, list(self.group_map(env)), "info")

    def state_spec(self, env: EnvBase) -> Composite | None:
        return None

    def action_spec(self, env: EnvBase) -> Composite:
        spec: Composite = env.full_action_spec
        return spec

    def action_mask_spec(self, env: EnvBase) -> Composite | None:
        return None

    @staticmethod
    def env_name() -> str:
        return api.ENV_NAME

    @staticmethod
    def log_info(batch: TensorDictBase) -> dict[str, float]:
        """``collection/<group>/arrived_fraction``: of the episodes that ended in the batch,
        the fraction of each group's cells that arrived (were terminated, not truncated)."""
        out: dict[str, float] = {}
        ended = batch.get(("next", "done")).squeeze(-1)
        if not ended.any():
            return out
        for group in batch.get("next").keys():
            if ("next", group, "terminated") in batch.keys(True):
                arrived = batch.get(("next", group, "terminated"))[ended]
                out[f"collection/{group}/arrived_fraction"] = arrived.float().mean().item()
        return out


class CrestrlTask(Task):
    """crestrl's BenchMARL tasks, one member per name of
    :data:`~crestrl.integrations.benchmarl.TASKS`; their YAML files are crestrl's own."""

    LEADERS_COA = None
    LEADERS_FOLLOWERS = None
    LEADERS_FOLLOWERS_LEADER_C3A = None

    @staticmethod
    def associated_class() -> type[TaskClass]:
        return CrestrlClass

    def get_from_yaml(self, path: str | None = None) -> TaskClass:
        """The task with the keys of its YAML file (crestrl's, unless ``path`` names one)."""
        keys = api.read_task_config(path if path is not None else self.name.lower())
        return self.get_task(config=dataclasses.asdict(keys))


class ArrivalCallback(Callback):
    """Adds ``arrived_fraction`` (all cells) and ``<group>_arrived_fraction`` to every
    evaluation step of BenchMARL's marl-eval JSON and its loggers: per evaluation episode,
    the fraction of cells that arrived."""

    def on_evaluation_end(self, rollouts: list[TensorDictBase]) -> None:
        exp = self.experiment
        per_group: dict[str, list[torch.Tensor]] = {}
        cells = []
        for r in rollouts:
            arrived = []
            for group in exp.group_map:
                a = r.get(("next", group, "terminated")).any(dim=0).float().squeeze(-1)
                per_group.setdefault(group, []).append(a.mean())
                arrived.append(a)
            cells.append(torch.cat(arrived).mean())
        metrics = {"arrived_fraction": torch.stack(cells)}
        metrics.update({f"{g}_arrived_fraction": torch.stack(v) for g, v in per_group.items()})
        writer = exp.logger.json_writer
        if writer is not None:
            writer.write(
                total_frames=exp.total_frames,
                metrics=metrics,
                evaluation_step=exp.total_frames // exp.config.evaluation_interval,
            )
        exp.logger.log(
            {f"eval/{k}": v.mean().item() for k, v in metrics.items()},
            step=exp.n_iters_performed,
        )


def policy_function(
    experiment: Any,
) -> Callable[[Mapping[str, np.ndarray]], dict[str, np.ndarray]]:
    """See :func:`crestrl.integrations.benchmarl.policy_function`."""
    from torchrl.envs.utils import ExplorationType, set_exploration_type

    policies = experiment.group_policies  # one per group: any subset of groups can act

    def act(observations: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
        out = {}
        for group, obs in observations.items():
            x = torch.as_tensor(np.asarray(obs, dtype=np.float32))
            td = TensorDict(
                {group: TensorDict({"observation": x}, batch_size=x.shape[:2])},
                batch_size=x.shape[:1],
            )
            with torch.no_grad(), set_exploration_type(ExplorationType.DETERMINISTIC):
                action = policies[group](td).get((group, "action"))
            out[group] = action.numpy().astype(np.float64)
        return out

    return act


def register_tasks() -> type[CrestrlTask]:
    """See :func:`crestrl.integrations.benchmarl.register`."""
    from hydra.core.config_store import ConfigStore

    store = ConfigStore.instance()
    for member in CrestrlTask.__members__.values():
        name = member.name.lower()
        task_config_registry[f"{api.ENV_NAME}/{name}"] = member
        store.store(name=f"{api.ENV_NAME}_{name}_config", group="task", node=api.TaskConfig)
    return CrestrlTask
