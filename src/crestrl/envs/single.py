"""Gymnasium environment of the single-leader task (paper section 3.1)."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any, SupportsFloat

import gymnasium
import numpy as np
from gymnasium import spaces
from numpy.typing import NDArray

from crestrl.actions import action_dim
from crestrl.config import Config
from crestrl.drawing.render import EnvView
from crestrl.envs import task
from crestrl.envs._common import EpisodeSeeds, advance, check_render_mode, make_config
from crestrl.errors import ConfigError
from crestrl.world import Sensing, World

__all__ = ["SingleLeaderEnv"]

ObsType = NDArray[np.float32]
ActType = NDArray[np.floating]


class SingleLeaderEnv(gymnasium.Env[ObsType, ActType]):
    """One leader cell finds the placode by the Sdf1 gradient (Zhang et al., section 3.1).

    ## Description

    A neural crest leader cell of diameter 0.5 moves in a 10 x 10 box with impenetrable
    walls. A placode cell at the centre holds the chemo-attractant Sdf1, whose stationary field
    is computed once per scenario. Each step the agent chooses the direction of the cell's
    self-driven force (magnitude 0.4); contact repulsion, damping and the leapfrog integrator of
    :class:`crestrl.world.World` move it by dt = 0.1. The episode ends when the cell touches
    the placode. The physics is the world's; this class only adds the RL interface of
    :mod:`crestrl.envs.task`.

    ## Observation Space

    ``Box(float32)`` of the features in ``env.observation`` (default: the paper's 4):

    | index | observation                                   | min  | max |
    |-------|-----------------------------------------------|------|-----|
    | 0, 1  | position x / 10 - 0.5, y / 10 - 0.5           | -0.5 | 0.5 |
    | 2, 3  | unit Sdf1 gradient at the cell centre (c_x, c_y) | -1 | 1   |

    A ``'c3a'`` feature adds its unit gradient, which is zero for a lone cell.

    ## Action Space

    ``env.action = 'angle'`` (paper): ``Box(-1, 1, (1,), float32)``; a is clipped to [-1, 1]
    and the force points at psi = pi (a + 1). Note psi = 0 and 2 pi meet at the two ends of
    the range (docs/model/agents.md 2.9). ``'direction'``: ``Box(-1, 1, (2,), float32)``; the force
    points along a / |a| (not clipped: only the direction matters), an all-zero action means no
    self-driven force.

    ## Rewards

    ``env.step_reward`` = -0.1 per step, ``env.arrival_reward`` = 0 on the step that reaches
    the placode (paper section 2.3), so the return is -0.1 (steps - 1). With a positive
    ``leaders.w_local`` the local C3a reward is mixed in as for every cell
    (:func:`crestrl.envs.task.rewards`).

    ## Action repeat

    ``env.action_repeat`` = K (default 1, the paper) holds each action for K world steps and
    returns the sum of their rewards; the episode can end inside the hold, and then the step
    returns at once. A generic learner (TD3, SAC, PPO, ...) gets a usable signal from about
    K = 10: at K = 1 a random policy almost never reaches the placode, so every return looks
    the same. ``info['step']`` counts world steps, ``episode.max_steps`` too.

    ## Starting State

    Uniform over the box, not touching the placode (config ``start``). Episode k of root
    seed S starts from ``crestrl.seeding.episode_generators(S, k)[0]``: ``reset(seed=S)``
    starts episode 0 of S, every later ``reset()`` the next index, so a policy run through
    this env replays the episodes of ``crestrl simulate --seed S``. Without any seed, the root
    is drawn once from ``self.np_random``. ``reset(options={'episode': k})`` jumps to index k;
    other option keys are ignored.

    ## Episode End

    ``terminated``: the cell touched the placode (arrival, config ``arrival``).
    ``truncated``: ``episode.max_steps`` steps (paper: 10,000) without arrival. Never both.
    ``info``: ``episode_index`` (the episode's index under the root seed), ``step`` (world
    steps so far), ``arrival_step`` (-1 until arrival).

    ## Arguments

    ``gymnasium.make("crestrl/SingleLeader-v0", max_steps=500, action="direction")``

    * ``config``: a :class:`~crestrl.config.Config`, a TOML path or a scenario name
      (default ``"single_leader"``); it must have exactly one NC cell.
      A dict of a config's sections (what ``EnvSpec.to_json`` writes for a Config) is read
      like a TOML file, so ``gym.make(EnvSpec.from_json(env.spec.to_json()))`` rebuilds it.
    * ``overrides``: ``section.key=value`` strings, as ``crestrl --set``.
    * ``render_mode``: None, ``"rgb_array"`` (the Sdf1 heat map -- C3a when enabled -- the
      placode and the cell, (400, 400, 3) uint8) or ``"human"`` (that frame in a matplotlib
      window, drawn on every reset and step; with no display it goes to the Agg backend, and
      the first such window says so). Before the first reset a frame shows the field only.
    * ``max_steps``, ``observation``, ``action``, ``action_repeat``: shortcuts for
      ``episode.max_steps``, ``env.observation``, ``env.action`` and ``env.action_repeat``.
    """

    metadata: dict[str, Any] = {  # noqa: RUF012
        "render_modes": ["human", "rgb_array"],
        "render_fps": 10,
    }

    def __init__(
        self,
        config: Config | Mapping[str, Any] | str | Path = "single_leader",
        overrides: tuple[str, ...] | list[str] = (),
        render_mode: str | None = None,
        *,
        max_steps: int | None = None,
        observation: tuple[str, ...] | list[str] | str | None = None,
        action: str | None = None,
        action_repeat: int | None = None,
    ) -> None:
        self.config = cfg = make_config(
            config,
            overrides,
            max_steps=max_steps,
            observation=observation,
            action=action,
            action_repeat=action_repeat,
        )
        if cfg.n_cells != 1:
            raise ConfigError(
                f"SingleLeaderEnv needs exactly one NC cell, the scenario has {cfg.n_cells}; "
                "use crestrl.envs.parallel_env for several cells"
            )
        check_render_mode(render_mode, self.metadata["render_modes"])
        self.render_mode = render_mode
        self.world = World(cfg, 1)
        (self.group,) = task.feature_groups(cfg)
        low, high = task.feature_bounds(self.group.features)
        self.observation_space = spaces.Box(low, high, dtype=np.float32)
        self._action_dim = dim = action_dim(cfg.env.action)
        self.action_space = spaces.Box(-1.0, 1.0, (dim,), dtype=np.float32)
        self.seeds = EpisodeSeeds()
        self.episode = -1
        self._sensing: Sensing | None = None
        self._view = EnvView(self.metadata["render_fps"])

    def _obs(self, sensing: Sensing) -> ObsType:
        return task.observe(sensing, self.group.features, self.config.box.size)[0, 0]

    def _info(self) -> dict[str, Any]:
        return {
            "episode_index": self.episode,
            "step": int(self.world.step_count[0]),
            "arrival_step": int(self.world.arrival_step[0, 0]),
        }

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[ObsType, dict[str, Any]]:
        super().reset(seed=seed)
        if seed is not None:
            self.seeds.seed(seed)
        if options and "episode" in options:
            self.seeds.jump(options["episode"])
        self.episode, rng = self.seeds.take(self.np_random)
        self._sensing = self.world.reset([rng])
        if self.render_mode == "human":
            self._view.show(self.world, cells=self._sensing is not None)
        return self._obs(self._sensing), self._info()

    def step(self, action: ActType) -> tuple[ObsType, SupportsFloat, bool, bool, dict[str, Any]]:
        """One env step: ``(obs, reward, terminated, truncated, info)`` (see the class
        docstring for the reward, the episode end and ``info``)."""
        if self._sensing is None:
            raise RuntimeError("call reset() before step()")
        if self.world.ended[0]:
            raise RuntimeError("the episode has ended; call reset()")
        a = np.asarray(action, dtype=np.float64)
        if a.size != self._action_dim:
            raise ValueError(f"action must have shape ({self._action_dim},), got {a.shape}")
        tr = advance(self.world, self._sensing, a.reshape(1, 1, -1))
        self._sensing = tr.sensing
        if self.render_mode == "human":
            self._view.show(self.world, cells=self._sensing is not None)
        return (
            self._obs(tr.sensing),
            float(tr.rewards[0, 0]),
            bool(tr.result.terminated[0]),
            bool(tr.result.truncated[0]),
            self._info(),
        )

    def render(self) -> NDArray[np.uint8] | None:
        """The frame in ``"rgb_array"`` mode; in ``"human"`` mode show it and return None."""
        if self.render_mode is None:
            gymnasium.logger.warn(
                "render() without a render_mode; create the env with render_mode='rgb_array'"
            )
            return None
        return self._view.render(self.world, self.render_mode, cells=self._sensing is not None)

    def close(self) -> None:
        self._view.close()
