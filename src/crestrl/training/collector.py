"""Stepping the batched worlds with the learners: decisions held, closed and stored.

A :class:`Collector` owns the training env (a :class:`~crestrl.envs.batch.BatchEnv` of
``train.n_worlds`` worlds, same-step auto-reset) and the learners that act in it
(:mod:`crestrl.training.learners`). Each world holds a decision for ``train.action_repeat`` env
steps: the decision's reward is the discounted sum over its steps and its bootstrap factor
gamma^k, 0 when the cell arrived (termination), gamma^k when the episode was cut at the
training cap (truncation bootstraps), except for a learner with ``time_input``: its critic's
states end in the time left of the episode, and the cap ends the decision's value (discount
0). A closed decision (obs, raw action, reward, next obs, discount) goes to ``store``: the
learner's replay memory, or what a Ray rollout worker sends to the learner. Cell types that do
not learn act every step without noise.

The trainer and the rollout worker (:mod:`crestrl.training.rollouts`) both own one; the
learning itself is theirs.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numba
import numpy as np
from gymnasium.vector import AutoresetMode
from numpy.typing import NDArray

from crestrl._numba_setup import simulator_threads_here
from crestrl.agents.ddpg import with_time_left
from crestrl.config import Config
from crestrl.envs.batch import BatchEnv
from crestrl.envs.task import FeatureGroup
from crestrl.policies.rules import rule_directions
from crestrl.seeding import derived_seed
from crestrl.training.learners import continue_from, init_from, learning_types, make_agents
from crestrl.world import check_state

__all__ = ["Collector", "Episode", "Store", "train_config_for_env"]

#: Where closed decisions go: ``store(group, obs, raw, reward, next_obs, discount)``.
Store = Callable[..., None]
_OPEN = ("obs", "raw", "reward", "steps", "live")


def train_config_for_env(config: Config) -> Config:
    """The scenario as the training env runs it: direction actions, the training step cap.

    The action the worlds take is derived from the learners, not read from ``env.action``
    (the Gymnasium envs' action): each learner's ``[*_agent].action`` sets its actor's output,
    which its actor maps to a unit direction, so the training env always takes directions.
    Likewise a decision is held for ``train.action_repeat`` steps; ``env.action_repeat`` (the
    Gymnasium envs' hold) is 1 here, so the two holds never stack.
    """
    cap = config.train.episode_max_steps or config.episode.max_steps
    return config.replace(
        env=dataclasses.replace(config.env, action="direction", action_repeat=1),
        episode=dataclasses.replace(config.episode, max_steps=cap),
    )


@dataclass(frozen=True)
class Episode:
    """A training episode that ended: its index under the env's seed, its length, whether
    every required cell arrived, its return (the per-step mean over cells, summed), the mean
    arrival step of the cells that arrived (NaN: none did) and their fraction."""

    index: int
    steps: int
    terminated: bool
    ret: float
    mean_arrival: float
    arrived_fraction: float


@dataclass
class _Open:
    """Decisions in flight of one cell type, per (world, cell)."""

    obs: NDArray[np.float32]
    raw: NDArray[np.float32]
    reward: NDArray[np.float64]
    steps: NDArray[np.int64]
    live: NDArray[np.bool_]


class Collector:
    """The worlds of a run and the learners acting in them (see the module docstring).

    Args:
        config: the validated scenario, with its ``[train]`` and ``[*_agent]`` sections.
        store: where closed decisions go; None: each learner's replay memory.
    """

    def __init__(self, config: Config, store: Store | None = None) -> None:
        tc = config.train
        self.config = config
        self.k = tc.action_repeat
        self.cap = train_config_for_env(config).episode.max_steps  # the training episode cap
        # Both cores for the C3a fields, one thread for C3a-free worlds or under a spinning
        # threading layer (crestrl._numba_setup.simulator_threads; docs/model/agents.md 2.9).
        self.sim_threads = simulator_threads_here(tc.sim_threads, c3a=config.c3a.enabled)
        numba.set_num_threads(self.sim_threads)
        self.env = BatchEnv(
            train_config_for_env(config),
            tc.n_worlds,
            seed=derived_seed(config.seed, 99),
            keep_finished=False,
            autoreset_mode=AutoresetMode.SAME_STEP,
        )
        self.groups: tuple[FeatureGroup, ...] = self.env.groups
        self.agents = make_agents(config, self.groups)
        self.initialised = (
            init_from(self.agents, self.groups, Path(tc.init_from)) if tc.init_from else set()
        )
        self.learning = learning_types(config, self.groups)
        # A continuation's noise decays on from the exploring steps its learners had counted.
        self.steps_before = 0
        if tc.continue_from:
            continue_from(self.agents, self.groups, self.learning, Path(tc.continue_from))
            self.steps_before = max(self.agents[n].env_steps for n in self.learning)
        self.store: Store = store if store is not None else self._remember
        nb = tc.n_worlds
        self.left = np.zeros(nb, dtype=np.int64)  # env steps left of each world's decision
        self.directions = np.zeros((nb, self.env.n_cells, 2))
        self.ep_return = np.zeros(nb)
        self.open = {
            g.name: _Open(
                obs=np.zeros((nb, g.count, g.dim), np.float32),
                raw=np.zeros((nb, g.count, self.agents[g.name].raw_dim), np.float32),
                reward=np.zeros((nb, g.count)),
                steps=np.zeros((nb, g.count), np.int64),
                live=np.zeros((nb, g.count), bool),
            )
            for g in self.groups
        }
        self.obs = self.env.reset()
        for g in self.groups:
            self.agents[g.name].reset_noise(n_slots=nb * g.count)

    def _remember(self, name: str, *transitions: NDArray[Any]) -> None:
        self.agents[name].store(*transitions)

    def step(self, env_steps: int) -> list[Episode]:
        """One env step of every world; the episodes that ended in it, in world order.

        ``env_steps``: the run's count so far, which the exploration noise decays over.
        """
        need = self.left <= 0
        if need.any():
            self._decide(need, env_steps)
        self._act_frozen()
        # Only arrival (termination) zeroes the bootstrap, and the cap with time_input.
        obs, rewards, arrived, _truncated, info = self.env.step(self.directions)
        check_state(self.env.world, lambda b: int(self.env.episode_index[b]))
        self.left -= 1
        ended = info["ended"]
        round_end = self.left <= 0
        self.ep_return += rewards.mean(axis=1)
        for g in self.groups:
            if g.name not in self.learning:
                continue
            gamma = self.agents[g.name].config.gamma
            op = self.open[g.name]
            r = rewards[:, g.cells]
            op.reward += np.where(op.live, (gamma**op.steps) * r, 0.0)
            op.steps += op.live
            term = arrived[:, g.cells]
            close = op.live & (term | ended[:, None] | round_end[:, None])
            if close.any():
                agent = self.agents[g.name]
                obs_c, next_c = op.obs[close], info["final_obs"][g.name][close]
                done = term[close]
                if agent.config.time_input:
                    # The critic's states end in the time left; the training cap ends the value.
                    after = np.broadcast_to(info["steps"][:, None], close.shape)[close]
                    before = after - op.steps[close]
                    obs_c = with_time_left(obs_c, (self.cap - before) / self.cap)
                    next_c = with_time_left(next_c, (self.cap - after) / self.cap)
                    done = done | (after >= self.cap)
                disc = agent.discount(op.steps[close], done)
                self.store(g.name, obs_c, op.raw[close], op.reward[close], next_c, disc)
                op.live &= ~close
        episodes = [self._ended(b, info) for b in np.flatnonzero(ended).tolist()]
        self.obs = obs
        return episodes

    def _decide(self, need: NDArray[np.bool_], env_steps: int) -> None:
        """New exploring decisions for the worlds in ``need``."""
        moving = self.env.sensing.moving
        for g in self.groups:
            if g.name not in self.learning:
                continue
            agent = self.agents[g.name]
            agent.env_steps = self.steps_before + env_steps  # the noise decays over env steps
            o = self.obs[g.name]
            nb, n, d = o.shape
            raw, dirs = agent.act(o.reshape(nb * n, d), explore=True)
            raw3 = raw.reshape(nb, n, -1)
            op = self.open[g.name]
            op.obs[need] = o[need]
            op.raw[need] = raw3[need]
            op.reward[need] = 0.0
            op.steps[need] = 0
            op.live[need] = moving[need][:, g.cells]
            sel = self.directions[:, g.cells]
            sel[need] = dirs.reshape(nb, n, 2)[need]
            self.directions[:, g.cells] = sel
        self.left[need] = self.k

    def _act_frozen(self) -> None:
        """Directions of the types that do not learn, decided every step without noise."""
        frozen = [g for g in self.groups if g.name not in self.learning]
        if not frozen:
            return
        s = self.env.sensing
        for g in frozen:
            if g.name in self.initialised:
                o = self.obs[g.name]
                nb, n, d = o.shape
                dirs = self.agents[g.name].policy_directions(
                    o.reshape(nb * n, d), target=self.config.train.use_target_actor
                )
                self.directions[:, g.cells] = dirs.reshape(nb, n, 2)
            else:
                self.directions[:, g.cells] = rule_directions(s, self.env.world.w_local, g.cells)

    def _ended(self, b: int, info: dict[str, Any]) -> Episode:
        """World ``b``'s episode ended: its record; the new one decides at once, fresh noise."""
        steps = int(info["steps"][b])
        arr = info["arrival_step"][b]
        arrived = arr[arr >= 0]
        ret = float(self.ep_return[b])
        self.ep_return[b] = 0.0
        self.left[b] = 0
        for g in self.groups:
            n = g.count
            self.agents[g.name].reset_noise(slots=np.arange(b * n, (b + 1) * n))
        return Episode(
            index=int(info["episode_index"][b]),
            steps=steps,
            terminated=bool(info["terminated"][b]),
            ret=ret,
            mean_arrival=float(arrived.mean()) if arrived.size else float("nan"),
            arrived_fraction=float(arrived.size) / arr.size,
        )

    # ----------------------------------------------------------------- state

    def state_dict(self) -> dict[str, Any]:
        """Copies of the env's state (:meth:`BatchEnv.state_dict`) and of the decisions in
        flight: the steps left of each world's decision, the directions held, the returns so
        far and, per cell type, the open decisions (``open``)."""
        return {
            "env": self.env.state_dict(),
            "left": self.left.copy(),
            "directions": self.directions.copy(),
            "ep_return": self.ep_return.copy(),
            "open": {
                name: {k: getattr(op, k).copy() for k in _OPEN} for name, op in self.open.items()
            },
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore what :meth:`state_dict` gave; refuses an array of another shape (ValueError)."""
        mine = {"left": self.left, "directions": self.directions, "ep_return": self.ep_return}
        mine |= {f"open.{n}.{k}": getattr(op, k) for n, op in self.open.items() for k in _OPEN}
        theirs = {k: state[k] for k in ("left", "directions", "ep_return")}
        theirs |= {f"open.{n}.{k}": state["open"][n][k] for n in self.open for k in _OPEN}
        arrays = {k: np.asarray(v) for k, v in theirs.items()}
        for k, arr in arrays.items():
            if arr.shape != mine[k].shape:
                raise ValueError(
                    f"collector state {k!r} has shape {arr.shape}, expected {mine[k].shape}"
                )
        self.env.load_state_dict(state["env"])
        for k, arr in arrays.items():
            mine[k][...] = arr
        self.obs = self.env.observe(self.env.sensing)
