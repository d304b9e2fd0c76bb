"""Pieces every env class shares: config resolution, episode seeding, one RL step of a world.

The step itself is the world's (:meth:`crestrl.world.World.step`); this module only chains the
task functions of :mod:`crestrl.envs.task` around it, so no env re-implements any of it.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from crestrl.actions import action_dim, action_to_direction
from crestrl.config import Config, apply_overrides, load_config, resolve_config
from crestrl.envs import task
from crestrl.seeding import episode_generators
from crestrl.world import Sensing, StepResult, World

__all__ = ["EpisodeSeeds", "Transition", "advance", "check_render_mode", "make_config"]

# Keyword shortcuts of the env constructors and the config key each one sets.
SHORTCUTS: dict[str, tuple[str, str]] = {
    "max_steps": ("episode", "max_steps"),
    "observation": ("env", "observation"),
    "action": ("env", "action"),
    "action_repeat": ("env", "action_repeat"),
}


def make_config(
    config: Config | Mapping[str, Any] | str | Path,
    overrides: Sequence[str] = (),
    **shortcuts: Any,
) -> Config:
    """A validated config from a :class:`Config`, a mapping of its sections, a TOML path or a
    bundled scenario name.

    A mapping is what ``dataclasses.asdict`` makes of a Config, which is how Gymnasium's
    ``EnvSpec.to_json`` writes a ``config=Config(...)`` argument; it is read like a TOML file.
    ``overrides`` are ``section.key=value`` strings (as ``crestrl --set``); ``shortcuts`` are
    ``max_steps``, ``observation``, ``action`` and ``action_repeat`` (None = keep the config's
    value), applied after the overrides. The result is validated like a loaded file.
    """
    unknown = sorted(set(shortcuts) - set(SHORTCUTS))
    if unknown:
        raise TypeError(
            f"unknown keyword argument {unknown[0]!r}; the shortcuts are "
            f"{', '.join(SHORTCUTS)} (use overrides=['section.key=value'] for the rest)"
        )
    given = {k: v for k, v in shortcuts.items() if v is not None}
    if isinstance(config, Mapping):
        config = resolve_config(_plain(config), label="config mapping")
    if isinstance(config, Config):
        if not overrides and not given:
            return config
        raw = apply_overrides(config.to_dict(), overrides)
        label = config.scenario.name
    else:
        if not given:
            return load_config(config, overrides)
        loaded = load_config(config, overrides)
        raw, label = loaded.to_dict(), loaded.scenario.name
    for name, value in given.items():
        section, key = SHORTCUTS[name]
        if name == "observation":
            value = [value] if isinstance(value, str) else list(value)
        raw.setdefault(section, {})[key] = value
    return resolve_config(raw, label=label)


def _plain(value: Any) -> Any:
    """A mapping as plain dicts and lists (JSON gives lists where a Config holds tuples)."""
    if isinstance(value, Mapping):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_plain(v) for v in value]
    return value


def check_render_mode(mode: str | None, modes: Sequence[str]) -> None:
    """Raise ValueError naming the supported modes unless ``mode`` is None or one of them."""
    if mode is not None and mode not in modes:
        raise ValueError(
            f"render_mode {mode!r} is not supported; use None or one of {', '.join(modes)}"
        )


class EpisodeSeeds:
    """Root seed and episode counter: episode k starts from ``episode_generators(root, k)[0]``.

    This is the scheme of ``crestrl simulate --seed root``, so any env driven by the same
    policy replays the same episodes.
    """

    def __init__(self, root: int | None = None) -> None:
        self.root = root
        self.next_episode = 0

    def seed(self, root: int) -> None:
        """Restart at episode 0 of ``root``."""
        if root < 0:
            raise ValueError(f"seed must be >= 0, got {root}")
        self.root = int(root)
        self.next_episode = 0

    def jump(self, episode: int) -> None:
        """Make ``episode`` the next index (replay one start)."""
        if int(episode) < 0:
            raise ValueError(f"episode index must be >= 0, got {episode}")
        self.next_episode = int(episode)

    def take(self, fallback: np.random.Generator | None = None) -> tuple[int, np.random.Generator]:
        """(episode index, start generator) of the next episode.

        Without a root seed ever set, one is drawn once from ``fallback`` (the env's
        ``np_random``), so an unseeded env still runs one reproducible sequence of episodes.
        """
        if self.root is None:
            if fallback is None:
                raise RuntimeError("no root seed: pass seed= or a fallback generator")
            self.root = int(fallback.integers(0, 2**63 - 1))
        k = self.next_episode
        self.next_episode += 1
        return k, episode_generators(self.root, k)[0]


@dataclass(frozen=True)
class Transition:
    """One step of a world under RL actions. ``rewards`` (B, N) are 0 for cells that did not
    act (arrived before the step, or in a world that had ended); ``acted`` (B, N) marks those
    that did; ``sensing`` is the world's sensing after the step."""

    result: StepResult
    directions: NDArray[np.float64]
    rewards: NDArray[np.float64]
    acted: NDArray[np.bool_]
    sensing: Sensing


def advance(world: World, sensing: Sensing, actions: NDArray[np.floating]) -> Transition:
    """Map ``actions`` (B, N, A) to directions, hold them for ``env.action_repeat`` world
    steps and pay every cell the sum of its rewards over those steps.

    ``sensing`` must be the world's current sensing: the observation the actions were chosen
    on, whose C3a gradient the local reward of the first step scores (each later step scores
    the sensing before it). A world that ends inside the hold is not stepped again (the
    world's own rule), so a cell is paid only for the steps it acted in.
    """
    cfg = world.config
    nb, nc = world.n_worlds, world.n_cells
    a = np.asarray(actions, dtype=np.float64)
    dim = action_dim(cfg.env.action)
    if a.shape != (nb, nc, dim):
        raise ValueError(f"actions must have shape ({nb}, {nc}, {dim}), got {np.shape(actions)}")
    directions = action_to_direction(a, cfg.env.action)
    acted_first = sensing.moving & ~world.ended[:, None]
    total = np.zeros((nb, nc))
    arrived = np.zeros((nb, nc), dtype=bool)
    terminated = np.zeros(nb, dtype=bool)
    truncated = np.zeros(nb, dtype=bool)
    stepped = ~world.ended
    for k in range(cfg.env.action_repeat):
        if k and world.ended.all():
            break
        acted = sensing.moving & ~world.ended[:, None]
        result = world.step(directions, sensing)
        r = task.rewards(directions, sensing.c3a, result.arrived, world.w_local, cfg)
        total += np.where(acted, r, 0.0)
        arrived |= result.arrived
        terminated |= result.terminated
        truncated |= result.truncated
        sensing = world.sense()
    return Transition(
        result=StepResult(
            arrived=arrived, terminated=terminated, truncated=truncated, stepped=stepped
        ),
        directions=directions,
        rewards=total,
        acted=acted_first,
        sensing=sensing,
    )
