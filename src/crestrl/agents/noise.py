"""Exploration noise and a linear schedule for its scale.

Both noises draw only from the :class:`numpy.random.Generator` they are given, never from the
global NumPy or torch generators, so exploration is reproducible from the agent's seed and does
not depend on what else ran in the process.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["GaussianAngleNoise", "LinearSchedule", "OUNoise"]


def _slot_index(slots: ArrayLike | None, n: int) -> Any:
    """Index of the rows to reset: all rows for None, else the given slot numbers."""
    if slots is None:
        return slice(None)
    idx = np.asarray(slots, dtype=np.int64).reshape(-1)
    if idx.size and (idx.min() < -n or idx.max() >= n):
        raise IndexError(f"noise slots {idx.tolist()} out of range for {n} slots")
    return idx


class OUNoise:
    """Ornstein-Uhlenbeck process with mean 0 and an explicit time step (paper section 2.3).

    Each call of :meth:`sample` advances every element of the state ``x`` (shape ``shape``; the
    leading axis indexes environment slots) by one Euler-Maruyama step

        x <- x + theta (0 - x) dt + scale sigma sqrt(dt) N(0, 1)

    and returns the new ``x``. The stationary standard deviation is that of the continuous
    process, sigma / sqrt(2 theta) (0.365 for the paper's 0.15 / 0.2), up to the Euler error:
    exactly sigma / sqrt(theta (2 - theta dt)) for this recursion (0.380 at dt = 1). A smaller
    dt therefore makes the noise smoother in steps, not smaller; its correlation time is
    1 / (theta dt) samples. ``scale`` multiplies sigma, so a decay schedule can shrink the noise
    without resetting the process.
    """

    def __init__(
        self,
        shape: int | Sequence[int],
        theta: float,
        sigma: float,
        dt: float,
        rng: np.random.Generator,
    ) -> None:
        if theta <= 0 or dt <= 0 or sigma < 0:
            raise ValueError(f"need theta > 0, dt > 0, sigma >= 0; got {theta}, {dt}, {sigma}")
        if theta * dt > 1:
            raise ValueError(f"theta * dt = {theta * dt:g} > 1 overshoots the mean each step")
        self.shape: tuple[int, ...] = (shape,) if isinstance(shape, int) else tuple(shape)
        self.theta = float(theta)
        self.sigma = float(sigma)
        self.dt = float(dt)
        self.rng = rng
        self.scale = 1.0
        self.x: NDArray[np.float64] = np.zeros(self.shape)

    def reset(self, slots: ArrayLike | None = None) -> None:
        """Set the process back to its mean 0: all of it, or only rows ``slots`` of axis 0."""
        self.x[_slot_index(slots, self.shape[0] if self.shape else 1)] = 0.0

    def sample(self) -> NDArray[np.float64]:
        """Advance one step and return a copy of the state, shape ``shape``."""
        drift = self.theta * (0.0 - self.x) * self.dt
        shock = self.scale * self.sigma * np.sqrt(self.dt) * self.rng.standard_normal(self.shape)
        self.x = self.x + drift + shock
        return self.x.copy()

    def state_dict(self) -> dict[str, Any]:
        """The process state, its scale and the generator state (exact resume)."""
        return {
            "x": self.x.copy(),
            "scale": self.scale,
            "rng": self.rng.bit_generator.state,
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore what :meth:`state_dict` gave; refuses a state of another shape."""
        x = np.asarray(state["x"], dtype=np.float64)
        if x.shape != self.shape:
            raise ValueError(f"OU state has shape {x.shape}, this noise has {self.shape}")
        self.x = x.copy()
        self.scale = float(state["scale"])
        self.rng.bit_generator.state = state["rng"]


class GaussianAngleNoise:
    """Independent normal rotation angles (radians), standard deviation ``scale * sigma``.

    Stateless apart from its generator: :meth:`reset` does nothing and exists so both noises
    share one interface.
    """

    def __init__(
        self, sigma: float, rng: np.random.Generator, shape: int | Sequence[int] = 1
    ) -> None:
        if sigma < 0:
            raise ValueError(f"sigma = {sigma} must be >= 0")
        self.shape: tuple[int, ...] = (shape,) if isinstance(shape, int) else tuple(shape)
        self.sigma = float(sigma)
        self.rng = rng
        self.scale = 1.0

    def reset(self, slots: ArrayLike | None = None) -> None:
        """Nothing to reset (the draws are independent); slots are only range-checked."""
        _slot_index(slots, self.shape[0] if self.shape else 1)

    def sample(self) -> NDArray[np.float64]:
        """Rotation angles in radians, shape ``shape``."""
        return self.scale * self.sigma * self.rng.standard_normal(self.shape)

    def state_dict(self) -> dict[str, Any]:
        """The noise scale and the generator state (exact resume)."""
        return {"scale": self.scale, "rng": self.rng.bit_generator.state}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore what :meth:`state_dict` gave."""
        self.scale = float(state["scale"])
        self.rng.bit_generator.state = state["rng"]


class LinearSchedule:
    """``value(t)`` goes linearly from ``start`` at t = 0 to ``end`` at t = ``steps``, then stays.

    ``steps = 0`` means no schedule: the value is ``start`` for every t.
    """

    def __init__(self, start: float, end: float, steps: int) -> None:
        if steps < 0:
            raise ValueError(f"steps = {steps} must be >= 0")
        self.start = float(start)
        self.end = float(end)
        self.steps = int(steps)

    def __call__(self, t: int) -> float:
        return self.value(t)

    def value(self, t: int) -> float:
        """The value at step ``t``: linear from ``start`` to ``end`` over ``steps``, then held."""
        if self.steps == 0:
            return self.start
        frac = min(max(t, 0), self.steps) / self.steps
        return self.start + frac * (self.end - self.start)
