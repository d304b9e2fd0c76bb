"""PettingZoo ``ParallelEnv`` of the multi-cell scenarios (paper sections 3.2 and 3.3)."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
from gymnasium import spaces
from gymnasium.utils import seeding
from numpy.typing import NDArray
from pettingzoo import ParallelEnv

from crestrl.actions import action_dim
from crestrl.config import Config
from crestrl.drawing.render import EnvView
from crestrl.envs import task
from crestrl.envs._common import EpisodeSeeds, advance, check_render_mode, make_config
from crestrl.world import Sensing, World

__all__ = ["CellsParallelEnv", "parallel_env"]

ObsType = NDArray[np.float32]
ActType = NDArray[np.floating]


class CellsParallelEnv(ParallelEnv[str, ObsType, ActType]):
    """Every NC cell of one box is an agent: ``leader_0..`` then ``follower_0..``.

    ## Agents

    ``possible_agents`` is fixed by the scenario; ``agents`` holds the cells still acting. A
    cell that arrives gets ``terminations[agent] = True`` on its arrival step (with its final
    observation and reward) and leaves ``agents``; what its body does afterwards is the
    world's arrival rule (docs/model/physics.md 2.5): under ``'remove'`` it has left the box, under
    ``'stay'`` and ``'chain'`` it remains where it touched, as an obstacle (and, for
    ``'chain'``, a target) for the others, but acts no more. When ``episode.max_steps`` is
    reached every remaining agent gets ``truncations[agent] = True``. When the episode
    terminates early because every *required* cell arrived (``arrival.required = 'leaders'``),
    the cells still moving are truncated: their own task was cut off, not completed. An agent
    is never both terminated and truncated.

    ``keep_arrived=True`` (our own "black death", for parameter-shared training that needs a
    fixed agent list, e.g. SuperSuit's ``pettingzoo_env_to_vec_env_v1``): an arrived agent
    stays in ``agents`` until the episode ends, with reward 0, its observation held at the one
    of its arrival step and ``infos[agent]['arrived'] = True``; it is neither terminated nor
    truncated before then. When the episode ends every agent leaves: the arrived ones
    terminated, the others truncated.

    ## Observations, actions, rewards

    Per agent, from :mod:`crestrl.envs.task`: the features of its type
    (:func:`~crestrl.envs.task.features_for`; default leaders (x, y, Sdf1) plus C3a with CoA,
    followers (x, y, C3a)) as a float32 ``Box``; the action ``Box(-1, 1, (A,))`` of
    ``env.action`` ('angle': psi = pi (a + 1), 'direction': a 2-D vector); the reward
    R = w_l R_local + (1 - w_l) R_step with the cell type's w_l (leaders 0 without CoA, 0.3 with,
    followers 1). Every agent whose cell still moves must be given an action each step;
    actions for agents that are no longer live (arrived, or kept by ``keep_arrived``) are
    ignored, as PettingZoo's own conversion wrappers do, so a client that sends an action for
    every possible agent (TorchRL's ``PettingZooWrapper(use_mask=True, done_on_any=False)``)
    runs whole episodes. A name that is not a possible agent is an error.

    ``env.action_repeat`` = K holds each action for K world steps and sums the rewards
    (default 1, the paper; see :class:`~crestrl.envs.SingleLeaderEnv`).

    ``infos[agent]``: ``episode_index`` (the episode's index under the root seed), ``step``
    (world steps so far), ``arrival_step`` (-1 until arrived), ``arrived`` (bool).

    ## Seeding

    As :class:`~crestrl.envs.SingleLeaderEnv`: ``reset(seed=S)`` starts episode 0 of root seed
    S, later ``reset()`` calls the next indices; episode k starts from
    ``episode_generators(S, k)[0]``, as in ``crestrl simulate --seed S``.
    ``options={'episode': k}`` jumps to index k; other keys are ignored.

    ## Arguments

    As :func:`parallel_env`: ``config`` (a Config, TOML path or scenario name), ``overrides``
    (``section.key=value``), ``render_mode`` (None, ``"rgb_array"`` or ``"human"``: the
    frame in a matplotlib window on every reset and step, Agg with no display; as
    :class:`~crestrl.envs.SingleLeaderEnv`), ``keep_arrived`` and the shortcuts ``max_steps``,
    ``observation``, ``action``, ``action_repeat``.
    """

    metadata: dict[str, Any] = {  # noqa: RUF012
        "name": "crestrl_cells_v0",
        "render_modes": ["human", "rgb_array"],
        "render_fps": 10,
        "is_parallelizable": True,
    }

    def __init__(
        self,
        config: Config | Mapping[str, Any] | str | Path = "leaders_coa",
        overrides: tuple[str, ...] | list[str] = (),
        render_mode: str | None = None,
        *,
        keep_arrived: bool = False,
        **shortcuts: Any,
    ) -> None:
        check_render_mode(render_mode, self.metadata["render_modes"])
        self.config = cfg = make_config(config, overrides, **shortcuts)
        self.render_mode = render_mode
        self.keep_arrived = bool(keep_arrived)
        self.world = World(cfg, 1)
        self.groups = task.feature_groups(cfg)
        dim = action_dim(cfg.env.action)
        self.possible_agents = [f"{g.name}_{i}" for g in self.groups for i in range(g.count)]
        self.agents: list[str] = []
        self._index = {a: i for i, a in enumerate(self.possible_agents)}
        self._group_of: dict[str, task.FeatureGroup] = {}
        for g in self.groups:
            for i in range(g.count):
                self._group_of[f"{g.name}_{i}"] = g
        # One space object per agent, built once: PettingZoo requires the same object on every
        # call (space seeding relies on it). A dict does that without lru_cache on a method,
        # which would keep every env alive in the cache.
        self._obs_spaces: dict[str, spaces.Box] = {}
        self._act_spaces: dict[str, spaces.Box] = {}
        for a, g in self._group_of.items():
            low, high = task.feature_bounds(g.features)
            self._obs_spaces[a] = spaces.Box(low, high, dtype=np.float32)
            self._act_spaces[a] = spaces.Box(-1.0, 1.0, (dim,), dtype=np.float32)
        self._dim = dim
        self.seeds = EpisodeSeeds()
        self.episode = -1
        self._np_random: np.random.Generator | None = None
        self._sensing: Sensing | None = None
        self._view = EnvView(self.metadata["render_fps"])
        self._held: dict[str, ObsType] = {}  # keep_arrived: observations at arrival

    def observation_space(self, agent: str) -> spaces.Box:
        return self._obs_spaces[agent]

    def action_space(self, agent: str) -> spaces.Box:
        return self._act_spaces[agent]

    def _observations(self, sensing: Sensing, agents: list[str]) -> dict[str, ObsType]:
        obs = task.observe_groups(sensing, self.groups, self.config.box.size)
        out = {}
        for a in agents:
            g = self._group_of[a]
            out[a] = obs[g.name][0, self._index[a] - g.start]
        return out

    def _infos(self, agents: list[str]) -> dict[str, dict[str, Any]]:
        w = self.world
        step = int(w.step_count[0])
        return {
            a: {
                "episode_index": self.episode,
                "step": step,
                "arrival_step": int(w.arrival_step[0, self._index[a]]),
                "arrived": bool(w.arrival_step[0, self._index[a]] >= 0),
            }
            for a in agents
        }

    def reset(
        self, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, ObsType], dict[str, dict[str, Any]]]:
        if seed is not None:
            self._np_random, _ = seeding.np_random(seed)
            self.seeds.seed(seed)
        elif self._np_random is None:
            self._np_random, _ = seeding.np_random()
        if options and "episode" in options:
            self.seeds.jump(options["episode"])
        self.episode, rng = self.seeds.take(self._np_random)
        self._sensing = self.world.reset([rng])
        self.agents = list(self.possible_agents)
        self._held = {}
        if self.render_mode == "human":
            self._view.show(self.world, cells=self._sensing is not None)
        return self._observations(self._sensing, self.agents), self._infos(self.agents)

    def step(
        self, actions: dict[str, ActType]
    ) -> tuple[
        dict[str, ObsType],
        dict[str, float],
        dict[str, bool],
        dict[str, bool],
        dict[str, dict[str, Any]],
    ]:
        if self._sensing is None or not self.agents:
            raise RuntimeError("no live agents: call reset()")
        moving = self._sensing.moving[0]
        unknown = [n for n in actions if n not in self._index]
        missing = [n for n in self.agents if moving[self._index[n]] and n not in actions]
        if unknown or missing:
            raise ValueError(
                f"actions must be given for every agent whose cell still moves; missing "
                f"{missing}, not agents of this env {unknown}"
            )
        a = np.zeros((1, self.world.n_cells, self._dim))
        for name, act in actions.items():
            i = self._index[name]
            if moving[i]:
                a[0, i] = np.asarray(act, dtype=np.float64).reshape(self._dim)
        live = self.agents
        tr = advance(self.world, self._sensing, a)
        self._sensing = tr.sensing
        res = tr.result
        episode_over = bool(res.terminated[0] or res.truncated[0])
        arrived = {n: bool(self.world.arrival_step[0, self._index[n]] >= 0) for n in live}
        if self.keep_arrived:
            terminations = {n: episode_over and arrived[n] for n in live}
        else:
            terminations = {n: bool(res.arrived[0, self._index[n]]) for n in live}
        truncations = {n: episode_over and not terminations[n] for n in live}
        rewards = {n: float(tr.rewards[0, self._index[n]]) for n in live}
        obs = self._observations(tr.sensing, live)
        if self.keep_arrived:
            for n in live:
                if arrived[n]:
                    obs[n] = self._held.setdefault(n, obs[n])
        infos = self._infos(live)
        self.agents = [n for n in live if not (terminations[n] or truncations[n])]
        if self.render_mode == "human":
            self._view.show(self.world, cells=self._sensing is not None)
        return obs, rewards, terminations, truncations, infos

    def render(self) -> NDArray[np.uint8] | None:
        """The frame in ``"rgb_array"`` mode; in ``"human"`` mode show it and return None."""
        if self.render_mode is None:
            return None
        return self._view.render(self.world, self.render_mode, cells=self._sensing is not None)

    def close(self) -> None:
        self._view.close()


def parallel_env(
    scenario_or_config: Config | Mapping[str, Any] | str | Path = "leaders_coa",
    overrides: tuple[str, ...] | list[str] = (),
    render_mode: str | None = None,
    *,
    keep_arrived: bool = False,
    **shortcuts: Any,
) -> CellsParallelEnv:
    """The PettingZoo env of a scenario (``leaders_cil``, ``leaders_coa``,
    ``leaders_followers`` or any config/TOML path).

    ``overrides`` are ``section.key=value`` strings; ``keep_arrived`` keeps arrived agents in
    the agent list until the episode ends (black death); ``shortcuts`` are ``max_steps``,
    ``observation``, ``action`` and ``action_repeat`` (see :class:`CellsParallelEnv`).
    """
    return CellsParallelEnv(
        scenario_or_config, overrides, render_mode, keep_arrived=keep_arrived, **shortcuts
    )
