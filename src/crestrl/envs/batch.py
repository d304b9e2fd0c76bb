"""The native batched view of the task: B worlds, every NC cell an agent, arrays in and out.

This is what training and large evaluations use: one :class:`~crestrl.world.World` of B boxes
stepped by the compiled kernels, observations grouped per cell type, rewards from
:mod:`crestrl.envs.task`. The Gymnasium vector env is a thin layer over it.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from gymnasium.vector import AutoresetMode
from numpy.typing import NDArray

from crestrl.actions import action_dim
from crestrl.config import Config
from crestrl.envs import task
from crestrl.envs._common import EpisodeSeeds, advance, make_config
from crestrl.world import Sensing, World

__all__ = ["BatchEnv", "FinishedEpisode", "autoreset_mode_of"]

Obs = dict[str, NDArray[np.float32]]


def autoreset_mode_of(mode: AutoresetMode | str) -> AutoresetMode:
    """``mode`` as an :class:`~gymnasium.vector.AutoresetMode` of the two supported ones."""
    supported = (AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP)
    if isinstance(mode, str) and not isinstance(mode, AutoresetMode):
        by_text = {m.value.lower(): m for m in supported} | {m.name.lower(): m for m in supported}
        found = by_text.get(mode.lower())
        if found is not None:
            mode = found
    if mode not in supported:
        raise ValueError(
            f"autoreset_mode {mode!r} is not supported; use AutoresetMode.NEXT_STEP or "
            "AutoresetMode.SAME_STEP"
        )
    return AutoresetMode(mode)


@dataclass(frozen=True)
class FinishedEpisode:
    """One ended episode: its index under the env's root seed, the arrival step of every NC
    cell (None = did not arrive), its length and whether it terminated (every required cell
    arrived) rather than being truncated at ``episode.max_steps``."""

    episode: int
    arrival_steps: tuple[int | None, ...]
    steps: int
    terminated: bool


class BatchEnv:
    """B independent boxes of one scenario with same-step (default) or next-step auto-reset.

    Observations are a dict ``{group: (B, n_g, D_g) float32}``, one entry per cell type
    present (``'leader'``, ``'follower'``; see :func:`crestrl.envs.task.feature_groups` and
    :attr:`groups`, whose ``cells`` slice locates a group's cells among the N). Actions are one
    array (B, N, A) over all NC cells, leaders first; A = 1 (``env.action = 'angle'``) or 2.

    **Auto-reset (same step).** A world whose episode ends in a step is reset inside that
    step: the returned observation is the first one of its next episode, and
    ``info['final_obs']`` holds the last observation of the ended one (for every world; it
    equals the returned observation where ``info['ended']`` is False). No step is ever
    wasted on a finished world, and there is no "reset step" without an action. This is what
    the trainer uses.

    **Auto-reset (next step)**, ``autoreset_mode=AutoresetMode.NEXT_STEP`` (Gymnasium's
    default for vector envs): a world whose episode ends returns its last observation; the
    next :meth:`step` resets it instead of stepping it (its action is ignored, its reward is
    0, it is neither terminated nor truncated) and returns its first observation of the next
    episode; ``info['reset']`` marks those worlds.

    **Seeding.** Episode k of root seed S starts from ``episode_generators(S, k)[0]``
    (:mod:`crestrl.seeding`), exactly as ``crestrl simulate --seed S``. Indices are handed out
    in order of resets: the first :meth:`reset` gives worlds 0..B-1 episodes 0..B-1, and
    worlds that end in the same step take the next indices in increasing world order. An
    episode's outcome under a deterministic policy depends only on its index, never on B.

    Args:
        config: a :class:`~crestrl.config.Config`, a TOML path or a scenario name.
        n_worlds: the number of worlds stepped together, B.
        seed: root seed; None = ``config.seed``.
        overrides: ``section.key=value`` strings applied to ``config``.
        keep_finished: record every ended episode for :meth:`pop_finished` (switch off in
            long runs that read ``info`` instead and never pop).
        autoreset_mode: ``AutoresetMode.SAME_STEP`` (default) or ``NEXT_STEP`` (or their
            values ``'SameStep'``, ``'NextStep'``).
        shortcuts: ``max_steps``, ``observation``, ``action``, ``action_repeat`` (as the
            Gymnasium env).
    """

    def __init__(
        self,
        config: Config | str | Path,
        n_worlds: int,
        seed: int | None = None,
        overrides: tuple[str, ...] | list[str] = (),
        *,
        keep_finished: bool = True,
        autoreset_mode: AutoresetMode | str = AutoresetMode.SAME_STEP,
        **shortcuts: Any,
    ) -> None:
        self.autoreset_mode = autoreset_mode_of(autoreset_mode)
        self.config = cfg = make_config(config, overrides, **shortcuts)
        self.n_worlds = n_worlds
        self.world = World(cfg, n_worlds)
        self.groups = task.feature_groups(cfg)
        self.action_dim = action_dim(cfg.env.action)
        self.seeds = EpisodeSeeds(cfg.seed if seed is None else seed)
        self.episode_index = np.full(n_worlds, -1, dtype=np.int64)
        self.episodes_finished = 0
        self.keep_finished = keep_finished
        self._finished: list[FinishedEpisode] = []
        self._sensing: Sensing | None = None
        self._pending = np.zeros(n_worlds, dtype=bool)  # next-step mode: reset on next step

    @property
    def n_cells(self) -> int:
        """N, the NC cells of every box."""
        return self.world.n_cells

    @property
    def sensing(self) -> Sensing:
        """The sensing behind the last returned observation."""
        if self._sensing is None:
            raise RuntimeError("call reset() before step()")
        return self._sensing

    def observe(self, sensing: Sensing) -> Obs:
        """The observation dict of ``sensing``, one (B, n_g, D_g) array per group."""
        return task.observe_groups(sensing, self.groups, self.config.box.size)

    def state_dict(self) -> dict[str, Any]:
        """Everything the next steps depend on: the worlds (:meth:`World.state_dict`), the
        episode each world runs, the root seed and next episode index, the count of finished
        episodes and, in next-step mode, the worlds to reset on the next step. The episodes
        recorded for :meth:`pop_finished` are not part of it (pop them first)."""
        state: dict[str, Any] = {
            "world": self.world.state_dict(),
            "episode_index": self.episode_index.copy(),
            "seed_root": self.seeds.root,
            "next_episode": self.seeds.next_episode,
            "episodes_finished": self.episodes_finished,
        }
        if self.autoreset_mode is AutoresetMode.NEXT_STEP:
            state["pending"] = self._pending.copy()
        return state

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore what :meth:`state_dict` gave (same scenario, B and auto-reset mode) and sense
        the worlds again: the next :meth:`step` goes on from there, and
        ``observe(sensing)`` is the observation it continues from. Refused with a ValueError
        (the worlds' own included, :meth:`World.load_state_dict`) before anything is
        overwritten."""
        index = np.asarray(state["episode_index"], dtype=np.int64)
        if index.shape != self.episode_index.shape:
            raise ValueError(
                f"env state 'episode_index' has shape {index.shape}, this env "
                f"{self.episode_index.shape}"
            )
        pending = np.zeros(self.n_worlds, dtype=bool)
        if self.autoreset_mode is AutoresetMode.NEXT_STEP:
            pending[...] = np.asarray(state["pending"], dtype=bool)
        root = None if state["seed_root"] is None else int(state["seed_root"])
        next_episode, finished = int(state["next_episode"]), int(state["episodes_finished"])
        self.world.load_state_dict(state["world"])
        self.episode_index[...] = index
        self.seeds.root, self.seeds.next_episode = root, next_episode
        self.episodes_finished = finished
        self._pending = pending
        self._finished = []
        self._sensing = self.world.sense()

    def reset(self, seed: int | None = None) -> Obs:
        """Start new episodes in every world; ``seed`` restarts the episode count at 0."""
        if seed is not None:
            self.seeds.seed(seed)
        self._pending[:] = False
        self._sensing = self._start(np.arange(self.n_worlds))
        return self.observe(self._sensing)

    def _start(self, worlds: NDArray[np.int64]) -> Sensing:
        rngs = []
        for b in worlds:
            k, rng = self.seeds.take()  # the root is set by the constructor
            self.episode_index[b] = k
            rngs.append(rng)
        return self.world.reset(rngs, worlds=worlds)

    def step(
        self, actions: NDArray[np.floating]
    ) -> tuple[Obs, NDArray[np.float64], NDArray[np.bool_], NDArray[np.bool_], dict[str, Any]]:
        """Apply ``actions`` (B, N, A) to every world.

        Returns ``(obs, rewards, cell_terminated, truncated, info)``:

        * ``obs``: ``{group: (B, n_g, D_g)}``; for worlds that ended, the next episode's first
          (same step) or their last (next step; worlds reset in this call give their first).
        * ``rewards``: (B, N) per cell (:func:`crestrl.envs.task.rewards`); 0 for cells that
          had arrived before the step.
        * ``cell_terminated``: (B, N) the cell arrived in this step.
        * ``truncated``: (B,) the episode reached ``episode.max_steps`` (never together with
          ``info['terminated']``).
        * ``info``: ``terminated`` (B,) every required cell has arrived; ``ended`` (B,);
          ``final_obs`` the observation before any reset; ``episode_index`` (B,) index of
          episode that was stepped; ``arrival_step`` (B, N) its arrival steps (-1 = not
          arrived) and ``steps`` (B,) its length, both taken before the reset; ``reset`` (B,)
          worlds reset instead of stepped (next-step mode; else False).
        """
        sensing = self.sensing
        pending = self._pending.copy()
        tr = advance(self.world, sensing, actions)
        res = tr.result
        ended = res.terminated | res.truncated
        final_obs = self.observe(tr.sensing)
        info: dict[str, Any] = {
            "terminated": res.terminated,
            "ended": ended,
            "final_obs": final_obs,
            "episode_index": self.episode_index.copy(),
            "arrival_step": self.world.arrival_step.copy(),
            "steps": self.world.step_count.copy(),
            "reset": pending,
        }
        if self.autoreset_mode is AutoresetMode.NEXT_STEP:
            for b in np.flatnonzero(ended).tolist():
                self._record(b, bool(res.terminated[b]))
            self._pending = ended.copy()
            if pending.any():
                self._sensing = self._start(np.flatnonzero(pending))
                obs = self.observe(self._sensing)
            else:
                self._sensing = tr.sensing
                obs = {k: v.copy() for k, v in final_obs.items()}
            return obs, tr.rewards, res.arrived, res.truncated, info
        if ended.any():
            idx = np.flatnonzero(ended)
            for b in idx.tolist():
                self._record(b, bool(res.terminated[b]))
            self._sensing = self._start(idx)
            obs = self.observe(self._sensing)
        else:
            self._sensing = tr.sensing
            obs = {k: v.copy() for k, v in final_obs.items()}
        return obs, tr.rewards, res.arrived, res.truncated, info

    def _record(self, b: int, terminated: bool) -> None:
        self.episodes_finished += 1
        if not self.keep_finished:
            return
        steps = self.world.arrival_step[b]
        self._finished.append(
            FinishedEpisode(
                episode=int(self.episode_index[b]),
                arrival_steps=tuple(int(s) if s >= 0 else None for s in steps),
                steps=int(self.world.step_count[b]),
                terminated=terminated,
            )
        )

    def pop_finished(self) -> list[FinishedEpisode]:
        """The episodes that ended since the last call, in order of ending."""
        out, self._finished = self._finished, []
        return out
