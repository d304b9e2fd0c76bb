"""Gymnasium vector env of the single-leader task over :class:`~crestrl.envs.batch.BatchEnv`.

``gymnasium.make_vec("crestrl/SingleLeader-v0", num_envs=64,
vectorization_mode="vector_entry_point")`` builds it: the 64 boxes are one batched world
stepped by the compiled kernels, not 64 Python envs.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import gymnasium
import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode
from gymnasium.vector.utils import batch_space
from numpy.typing import NDArray

from crestrl.config import Config
from crestrl.drawing.render import Renderer
from crestrl.envs import task
from crestrl.envs._common import check_render_mode, make_config
from crestrl.envs.batch import BatchEnv, autoreset_mode_of
from crestrl.errors import ConfigError

__all__ = ["SingleLeaderVectorEnv"]

ObsType = NDArray[np.float32]
ActType = NDArray[np.floating]


class SingleLeaderVectorEnv(gymnasium.vector.VectorEnv[ObsType, ActType, NDArray[Any]]):
    """``num_envs`` single-leader boxes; the task of :class:`~crestrl.envs.SingleLeaderEnv`.

    Spaces: ``single_observation_space`` / ``single_action_space`` are those of the single env;
    observations come as (num_envs, D) float32, actions as (num_envs, A).

    **Auto-reset** (``autoreset_mode``, also in ``metadata['autoreset_mode']``):

    * ``AutoresetMode.NEXT_STEP`` (default, as Gymnasium's own vector envs): a box whose
      episode ends returns its last observation; the next ``step`` resets it instead of
      stepping it (its action is ignored; reward 0, not terminated, not truncated) and returns
      the first observation of its next episode. Gymnasium's vector wrappers
      (``NormalizeObservation``, ``RecordEpisodeStatistics``, ...) expect this mode.
    * ``AutoresetMode.SAME_STEP``: a box whose episode ends is reset in the same ``step``:
      the returned observation starts its next episode, ``infos['final_obs']`` (object
      array, set where ``infos['_final_obs']``) holds the last observation and
      ``infos['final_info']`` the last info of the ended episode. No step is spent on a reset.

    **Seeding.** One episode counter for the whole vector env: ``reset(seed=S)`` hands out
    episodes 0..num_envs-1 of root seed S to boxes 0..num_envs-1, and every later reset of a
    box takes the next index (boxes ending in the same step in increasing box order). Episode k
    starts from ``episode_generators(S, k)[0]`` like ``crestrl simulate --seed S``, so the
    episodes a policy plays are the same whatever ``num_envs`` is; only the order in which
    they finish changes. ``infos['episode_index']`` gives each box's current episode index.
    ``reset()`` without a seed continues the count (new episodes in every box); with no seed
    ever given, the root is drawn once from ``self.np_random``.

    ``env.action_repeat`` = K holds each action for K world steps, rewards summed (default 1,
    the paper; see :class:`~crestrl.envs.SingleLeaderEnv`).

    Args: ``num_envs``, ``autoreset_mode`` (an ``AutoresetMode`` or its value, ``'NextStep'``
    or ``'SameStep'``) and those of :class:`~crestrl.envs.SingleLeaderEnv` (``render_mode``
    None or ``"rgb_array"``).
    """

    metadata: dict[str, Any] = {  # noqa: RUF012
        "autoreset_mode": AutoresetMode.NEXT_STEP,
        "render_modes": ["rgb_array"],
        "render_fps": 10,
    }

    def __init__(
        self,
        num_envs: int = 1,
        config: Config | Mapping[str, Any] | str | Path = "single_leader",
        overrides: tuple[str, ...] | list[str] = (),
        render_mode: str | None = None,
        *,
        max_steps: int | None = None,
        observation: tuple[str, ...] | list[str] | str | None = None,
        action: str | None = None,
        action_repeat: int | None = None,
        autoreset_mode: AutoresetMode | str = AutoresetMode.NEXT_STEP,
    ) -> None:
        mode = autoreset_mode_of(autoreset_mode)
        cfg = make_config(
            config,
            overrides,
            max_steps=max_steps,
            observation=observation,
            action=action,
            action_repeat=action_repeat,
        )
        if cfg.n_cells != 1:
            raise ConfigError(
                f"SingleLeaderVectorEnv needs exactly one NC cell, the scenario has "
                f"{cfg.n_cells}; use crestrl.envs.BatchEnv for several cells"
            )
        check_render_mode(render_mode, self.metadata["render_modes"])
        # Per instance: wrappers read the mode from metadata.
        self.metadata = {**type(self).metadata, "autoreset_mode": mode}
        self.autoreset_mode = mode
        self.config = cfg
        self.num_envs = num_envs
        self.render_mode = render_mode
        self.batch = BatchEnv(cfg, num_envs, autoreset_mode=mode)
        self._seeded = False  # the root comes from reset(seed=...) or, once, from np_random
        (self.group,) = self.batch.groups
        low, high = task.feature_bounds(self.group.features)
        self.single_observation_space = spaces.Box(low, high, dtype=np.float32)
        self.single_action_space = spaces.Box(-1.0, 1.0, (self.batch.action_dim,), dtype=np.float32)
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self.action_space = batch_space(self.single_action_space, num_envs)
        self._renderer: Renderer | None = None

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[ObsType, dict[str, Any]]:
        super().reset(seed=seed)
        del options  # every box is reset: no partial resets (no DISABLED mode)
        if seed is None and not self._seeded:
            seed = int(self.np_random.integers(0, 2**63 - 1))
        self._seeded = True
        obs = self.batch.reset(seed)
        return obs[self.group.name][:, 0], self._infos()

    def _infos(self) -> dict[str, Any]:
        return {
            "episode_index": self.batch.episode_index.copy(),
            "_episode_index": self._all(),
        }

    def _all(self) -> NDArray[np.bool_]:
        return np.ones(self.num_envs, dtype=bool)

    def step(
        self, actions: ActType
    ) -> tuple[ObsType, NDArray[np.float64], NDArray[np.bool_], NDArray[np.bool_], dict[str, Any]]:
        a = np.asarray(actions, dtype=np.float64)
        if a.shape != self.action_space.shape:
            raise ValueError(f"actions must have shape {self.action_space.shape}, got {a.shape}")
        obs, rewards, _, truncated, info = self.batch.step(a[:, None, :])
        terminated = info["terminated"]
        infos = self._infos()
        ended = np.flatnonzero(info["ended"])
        if ended.size and self.autoreset_mode is AutoresetMode.SAME_STEP:
            final_obs = info["final_obs"][self.group.name][:, 0]
            for b in ended.tolist():
                last = {
                    "episode_index": int(info["episode_index"][b]),
                    "step": int(info["steps"][b]),
                    "arrival_step": int(info["arrival_step"][b, 0]),
                }
                infos = self._add_info(infos, {"final_obs": final_obs[b], "final_info": last}, b)
        return (
            obs[self.group.name][:, 0],
            rewards[:, 0].copy(),
            terminated.copy(),
            truncated.copy(),
            infos,
        )

    def render(self) -> tuple[NDArray[np.uint8], ...] | None:
        """One frame per box (see :class:`~crestrl.envs.SingleLeaderEnv`)."""
        if self.render_mode is None:
            gymnasium.logger.warn("render() without a render_mode")
            return None
        if self._renderer is None:
            self._renderer = Renderer()
        return tuple(self._renderer.draw(self.batch.world, b) for b in range(self.num_envs))

    def close_extras(self, **kwargs: Any) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
