"""The action rules: how an action becomes a force direction, shared by the envs, the learners
and the policies.

A cell's action is an angle value a in [-1, 1] with force angle psi = pi (a + 1) (paper section
2.3, :func:`angle_to_psi`) or a 2-D vector u with direction u / |u| (docs/model/agents.md 2.9). The
zero-vector rule: a vector no longer than :data:`UNIT_EPS` (an exact zero included) has no
direction, (0, 0), and so no self-driven force (:func:`unit`); the sensed gradients follow it
too. The learners' torch and numba twins of these rules compute in float32 and are tested equal
to them (tests/agents/test_agents_action_rule.py).
"""

from __future__ import annotations

import math
from typing import Any, Literal

import numpy as np
import numpy.typing as npt

from crestrl.errors import ConfigError

__all__ = [
    "UNIT_EPS",
    "ActionMode",
    "action_dim",
    "action_to_direction",
    "angle_to_psi",
    "direction_to_action",
    "unit",
]

F64 = npt.NDArray[np.float64]
#: What an action is: one angle value or a 2-D direction (docs/model/agents.md 2.9).
ActionMode = Literal["angle", "direction"]

#: Vectors no longer than this have no direction (``unit`` returns (0, 0) for them).
UNIT_EPS = 1e-12


def unit(vectors: npt.ArrayLike, eps: float = UNIT_EPS) -> F64:
    """Unit vectors along the last axis: ``(M, 2)`` in, ``(M, 2)`` out (any ``(..., 2)`` works).

    Rows with norm <= eps become exactly ``(0, 0)`` so that a cell in a flat field gets no
    direction rather than a noise-amplified one, and nothing is divided by (almost) zero.
    """
    v = np.asarray(vectors, dtype=np.float64)
    if v.ndim == 0 or v.shape[-1] != 2:
        raise ConfigError(f"unit: need vectors of shape (..., 2), got {v.shape}")
    norm = np.hypot(v[..., 0], v[..., 1])
    out = np.zeros_like(v)
    ok = norm > eps
    out[ok] = v[ok] / norm[ok][:, None]
    return out


def action_dim(mode: ActionMode | str) -> int:
    """A: 1 for ``'angle'``, 2 for ``'direction'``."""
    if mode == "angle":
        return 1
    if mode == "direction":
        return 2
    raise ValueError(f"unknown action mode {mode!r}; choose angle or direction")


def angle_to_psi(a: Any) -> Any:
    """Force angle psi = pi (a + 1) of an angle action a in [-1, 1] (paper section 2.3).

    Plain arithmetic, so one rule serves NumPy arrays (the env), torch tensors (the torch
    learner) and float32 arrays (the numba learner), each in its own precision.
    """
    return math.pi * (a + 1.0)


def action_to_direction(actions: npt.NDArray[np.floating], mode: ActionMode | str) -> F64:
    """Force directions (..., 2) from actions (..., A) (docs/model/agents.md 2.9).

    ``'angle'``: a is clipped to [-1, 1] and psi = :func:`angle_to_psi` (a), direction
    (cos psi, sin psi). ``'direction'``: a / |a| (:func:`unit`), not clipped (the length carries
    no meaning, so clipping would only bend the direction).

    A vector no longer than ``UNIT_EPS`` (an exact zero included) gives (0, 0): no self-driven
    force. That is what a rule policy without a cue sends to make its cell rest, and the
    learners read their own outputs the same way, so nothing invents a direction (such as +x)
    that the vector does not have.
    """
    a = np.asarray(actions, dtype=np.float64)
    if a.ndim == 0 or a.shape[-1] != action_dim(mode):
        raise ValueError(
            f"{mode!r} actions must have shape (..., {action_dim(mode)}), got {np.shape(actions)}"
        )
    if not np.isfinite(a).all():
        raise ValueError("actions contain NaN or inf")
    if mode == "angle":
        psi = angle_to_psi(np.clip(a[..., 0], -1.0, 1.0))
        return np.stack([np.cos(psi), np.sin(psi)], axis=-1)
    return unit(a)


def direction_to_action(directions: npt.NDArray[np.floating], mode: ActionMode | str) -> F64:
    """The action (..., A) whose :func:`action_to_direction` is ``directions`` (..., 2).

    ``'angle'``: a = psi / pi - 1 with psi = atan2(y, x) taken in [0, 2 pi), so a in [-1, 1);
    a zero direction maps to a = -1 (psi = 0): the angle action cannot say "no force".
    ``'direction'``: the direction itself. Used to drive rule policies through the envs.
    """
    d = np.asarray(directions, dtype=np.float64)
    if mode == "angle":
        psi = np.mod(np.arctan2(d[..., 1], d[..., 0]), 2.0 * np.pi)
        return (psi / np.pi - 1.0)[..., None]
    action_dim(mode)
    return d.copy()
