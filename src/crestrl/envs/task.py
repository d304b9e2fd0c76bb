"""The RL task on top of the world: observation features, action mapping and rewards.

Everything here is a small pure function over a :class:`~crestrl.world.Sensing` and arrays, so
the Gymnasium env, the vector env, the PettingZoo env and the batched trainer view all share one
definition of what a cell observes, how an action becomes a force direction (the rules of
:mod:`crestrl.actions`, re-exported here) and what it is paid. Shapes: B worlds, N NC cells, D
observation features, A action dimensions.

Paper references (Zhang et al. 2020): the state (x, y, c_x, c_y) with the position rescaled to
(-0.5, 0.5) (section 2.3, docs/model/physics.md 2.6), the action psi = pi (a + 1)
(docs/model/agents.md 2.9), the step reward -0.1 / 0 on arrival, the local reward R_local =
exp(-beta^2) - 1 and the mixture R = w_l R_local + (1 - w_l) R_step (sections 2.3 and 3.2).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import NDArray

# The action rules live below the world, shared with the learners and policies.
from crestrl.actions import (
    action_dim,
    action_to_direction,
    angle_to_psi,
    direction_to_action,
)
from crestrl.config import Config, EnvConfig
from crestrl.world import Sensing

__all__ = [
    "FEATURE_DIMS",
    "FeatureGroup",
    "action_dim",
    "action_to_direction",
    "angle_to_psi",
    "direction_to_action",
    "feature_bounds",
    "feature_groups",
    "features_for",
    "local_reward",
    "mixed_reward",
    "observe",
    "observe_groups",
    "rewards",
    "step_reward",
]

F64 = NDArray[np.float64]
F32 = NDArray[np.float32]
Feature = Literal["position", "sdf1", "c3a"]

FEATURE_DIMS: dict[str, int] = {"position": 2, "sdf1": 2, "c3a": 2}
"""Width of every observable feature."""

# ----------------------------------------------------------------------------- observation


def _type_features(w_local: float, c3a_enabled: bool) -> tuple[str, ...]:
    """Default features of one cell type: what its guidance and its reward need."""
    out = ["position"]
    if w_local != 1.0:  # a follower (w = 1) is paid for C3a alignment only; Sdf1 is noise to it
        out.append("sdf1")
    if w_local > 0.0 and c3a_enabled:  # the local reward scores the C3a direction
        out.append("c3a")
    return tuple(out)


def features_for(config: Config) -> list[tuple[str, ...]]:
    """Observed features of every NC cell, (N,) tuples, leaders first (docs/model/physics.md 2.6).

    ``config.env.observation`` when non-empty (the same for every cell), else per cell type:
    ``'position'``, then ``'sdf1'`` unless the type's ``w_local == 1``, then ``'c3a'`` when
    ``w_local > 0`` and C3a is enabled. A single leader gets the paper's (x, y, c_x, c_y).
    """
    chosen = tuple(config.env.observation)
    out: list[tuple[str, ...]] = []
    for kind in (config.leaders, config.followers):
        feats = chosen or _type_features(kind.w_local, config.c3a.enabled)
        out.extend([feats] * kind.count)
    return out


@dataclass(frozen=True)
class FeatureGroup:
    """The NC cells of one type, which share features and (in training) one agent.

    ``start:stop`` indexes the world's NC cells (leaders are 0..L-1, followers L..N-1).
    """

    name: Literal["leader", "follower"]
    features: tuple[str, ...]
    start: int
    stop: int

    @property
    def cells(self) -> slice:
        """The slice of the group's cells among the world's N NC cells."""
        return slice(self.start, self.stop)

    @property
    def count(self) -> int:
        """Number of cells in the group."""
        return self.stop - self.start

    @property
    def dim(self) -> int:
        """Observation width D of one cell of the group."""
        return sum(FEATURE_DIMS[f] for f in self.features)


def feature_groups(config: Config) -> tuple[FeatureGroup, ...]:
    """One :class:`FeatureGroup` per cell type present, leaders first."""
    per_cell = features_for(config)
    n_leaders, n_cells = config.leaders.count, config.n_cells
    groups = (
        FeatureGroup("leader", per_cell[0], 0, n_leaders) if n_leaders else None,
        FeatureGroup("follower", per_cell[-1], n_leaders, n_cells) if n_cells > n_leaders else None,
    )
    return tuple(g for g in groups if g is not None)


def feature_bounds(features: Sequence[str]) -> tuple[F32, F32]:
    """(low, high) of the observation of ``features``, each (D,) float32.

    Positions lie in [-0.5, 0.5] and unit gradient components in [-1, 1].
    """
    lo, hi = [], []
    for f in features:
        bound = 0.5 if f == "position" else 1.0
        lo += [-bound] * FEATURE_DIMS[f]
        hi += [bound] * FEATURE_DIMS[f]
    return np.asarray(lo, dtype=np.float32), np.asarray(hi, dtype=np.float32)


def observe(
    sensing: Sensing,
    features: Sequence[str],
    box_size: float,
    cells: slice | NDArray[np.int64] | None = None,
) -> F32:
    """Observations of ``cells`` (default all), (B, n, D) float32 in the order of ``features``.

    ``'position'`` is ``p / box_size - 0.5`` (paper: rescaled to (-0.5, 0.5)); ``'sdf1'`` and
    ``'c3a'`` are the unit gradients as sensed (exactly zero where a cell senses no gradient,
    and always zero for C3a when C3a is disabled). Values are clipped to
    :func:`feature_bounds` so that a centre pressed a hair into a wall still lies in the
    observation space.
    """
    sel = slice(None) if cells is None else cells
    parts: list[F64] = []
    for f in features:
        if f == "position":
            parts.append(np.clip(sensing.positions[:, sel] / box_size - 0.5, -0.5, 0.5))
        elif f == "sdf1":
            parts.append(np.clip(sensing.sdf1[:, sel], -1.0, 1.0))
        elif f == "c3a":
            parts.append(np.clip(sensing.c3a[:, sel], -1.0, 1.0))
        else:
            raise ValueError(f"unknown observation feature {f!r}; choose position, sdf1 or c3a")
    return np.concatenate(parts, axis=-1).astype(np.float32)


def observe_groups(
    sensing: Sensing, groups: Sequence[FeatureGroup], box_size: float
) -> dict[str, F32]:
    """``{group.name: (B, group.count, group.dim) float32}`` for every group."""
    return {g.name: observe(sensing, g.features, box_size, g.cells) for g in groups}


# ----------------------------------------------------------------------------- reward


def local_reward(directions: F64, c3a_unit: F64) -> F64:
    """R_local = exp(-beta^2) - 1 per cell (paper 2.3), (..., 2) and (..., 2) -> (...).

    beta in [0, pi] is the angle between the force direction and the unit C3a gradient the
    cell sensed when it chose the action. Two edge cases the paper does not cover:

    * no C3a cue (a zero gradient: C3a disabled, or no other cell's C3a has reached the cell):
      R_local = 0, the best value -- there is nothing to imitate, so nothing is penalised;
    * a zero direction (only an all-zero 'direction' action) against a cue: beta = pi / 2, as
      for a perpendicular move, which likewise makes no progress along the cue.
    """
    d = np.asarray(directions, dtype=np.float64)
    c = np.asarray(c3a_unit, dtype=np.float64)
    dot = (d * c).sum(-1)
    cross = d[..., 0] * c[..., 1] - d[..., 1] * c[..., 0]
    # atan2(|cross|, dot) is accurate near 0 and pi, where arccos(dot) loses half its digits.
    beta = np.arctan2(np.abs(cross), dot)
    cue = np.hypot(c[..., 0], c[..., 1]) > 0.0
    moves = np.hypot(d[..., 0], d[..., 1]) > 0.0
    beta = np.where(moves, beta, 0.5 * np.pi)
    return np.where(cue, np.exp(-(beta**2)) - 1.0, 0.0)


def step_reward(arrived: NDArray[np.bool_], config: Config | EnvConfig) -> F64:
    """R_step per cell: ``env.step_reward`` (paper -0.1), ``env.arrival_reward`` (paper 0) on
    the step the cell arrives. (B, N) bool -> (B, N)."""
    env = config.env if isinstance(config, Config) else config
    return np.where(arrived, env.arrival_reward, env.step_reward)


def mixed_reward(r_local: F64, r_step: F64, w_local: NDArray[np.floating]) -> F64:
    """R = w_l R_local + (1 - w_l) R_step (paper 3.2), w_l per cell broadcast over (..., N).

    Leaders without CoA have w_l = 0 (R_step only), leaders with CoA 0.3 and followers 1.0
    (R_local only).
    """
    w = np.asarray(w_local, dtype=np.float64)
    return w * r_local + (1.0 - w) * r_step


def rewards(
    directions: F64,
    c3a_unit: F64,
    arrived: NDArray[np.bool_],
    w_local: NDArray[np.floating],
    config: Config | EnvConfig,
) -> F64:
    """Every cell's reward for one step, (B, N): :func:`mixed_reward` of the two parts.

    ``c3a_unit`` must be the sensing the action was chosen on, ``arrived`` the world's
    arrivals of this step. Cells that did not act (already arrived) are masked by the caller.
    """
    return mixed_reward(local_reward(directions, c3a_unit), step_reward(arrived, config), w_local)
