"""Replay memory: a NumPy ring buffer of transitions, sampled uniformly (paper Fig. 3).

A transition is (s, a, r, s', discount). ``a`` is what the critic sees (the tanh output for the
angle action, the unit vector for the direction action) and ``discount`` is the bootstrap factor
of the transition: gamma^k for a decision held k env steps that did not terminate (a truncated
episode still bootstraps), 0 when it terminated (see :func:`crestrl.agents.ddpg.discount_for`).
Storing the factor instead of a ``done`` flag lets one buffer hold action-repeat decisions of
different lengths and keeps truncation and termination apart.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np
import torch
from numpy.typing import ArrayLike, NDArray

__all__ = ["ReplayBuffer", "ReplaySample"]

_FIELDS = ("obs", "act", "reward", "next_obs", "discount")


class ReplaySample(NamedTuple):
    """A minibatch of B transitions as float32 torch tensors."""

    obs: torch.Tensor  # (B, obs_dim)
    act: torch.Tensor  # (B, act_dim), the critic-input action
    reward: torch.Tensor  # (B,)
    next_obs: torch.Tensor  # (B, obs_dim)
    discount: torch.Tensor  # (B,), gamma^k or 0 at termination


class ReplayBuffer:
    """Fixed-capacity ring buffer; once full, each new transition overwrites the oldest.

    ``rng`` is the buffer's own generator, used only by :meth:`sample`, so the sequence of
    minibatches is reproducible and is restored exactly by :meth:`load_state_dict`.
    """

    def __init__(self, capacity: int, obs_dim: int, act_dim: int, rng: np.random.Generator) -> None:
        if capacity < 1 or obs_dim < 1 or act_dim < 1:
            raise ValueError(
                f"capacity, obs_dim and act_dim must be >= 1; got {capacity}, {obs_dim}, {act_dim}"
            )
        self.capacity = int(capacity)
        self.obs_dim = int(obs_dim)
        self.act_dim = int(act_dim)
        self.rng = rng
        self.obs = np.zeros((capacity, obs_dim), dtype=np.float32)
        self.act = np.zeros((capacity, act_dim), dtype=np.float32)
        self.reward = np.zeros(capacity, dtype=np.float32)
        self.next_obs = np.zeros((capacity, obs_dim), dtype=np.float32)
        self.discount = np.zeros(capacity, dtype=np.float32)
        self.pointer = 0  # where the next transition goes
        self.size = 0

    def __len__(self) -> int:
        return self.size

    def add(
        self,
        obs: ArrayLike,
        act: ArrayLike,
        reward: ArrayLike,
        next_obs: ArrayLike,
        discount: ArrayLike,
    ) -> None:
        """Store B transitions: obs, next_obs (B, obs_dim); act (B, act_dim); reward, discount (B,).

        A single transition may be given without the leading axis. If B exceeds the capacity
        only the last ``capacity`` transitions are kept, as if they had been added one by one.
        """
        o = np.asarray(obs, dtype=np.float32).reshape(-1, self.obs_dim)
        b = o.shape[0]
        a = np.asarray(act, dtype=np.float32).reshape(b, self.act_dim)
        r = np.asarray(reward, dtype=np.float32).reshape(b)
        o2 = np.asarray(next_obs, dtype=np.float32).reshape(b, self.obs_dim)
        d = np.asarray(discount, dtype=np.float32).reshape(b)
        if b == 0:
            return
        if b > self.capacity:
            skipped = b - self.capacity
            self.pointer = (self.pointer + skipped) % self.capacity
            o, a, r, o2, d = o[skipped:], a[skipped:], r[skipped:], o2[skipped:], d[skipped:]
            b = self.capacity
        rows: Any = slice(self.pointer, self.pointer + b)  # no wrap: a slice, no index array
        if self.pointer + b > self.capacity:
            rows = (self.pointer + np.arange(b)) % self.capacity
        self.obs[rows] = o
        self.act[rows] = a
        self.reward[rows] = r
        self.next_obs[rows] = o2
        self.discount[rows] = d
        self.pointer = int((self.pointer + b) % self.capacity)
        self.size = min(self.size + b, self.capacity)

    def sample_indices(self, n: int) -> NDArray[np.int64]:
        """Ring rows (n,) of ``n`` transitions drawn uniformly with replacement: the draw that
        :meth:`sample` makes (one generator call), for learners that gather the rows themselves."""
        if self.size == 0:
            raise ValueError("cannot sample from an empty replay buffer")
        return self.rng.integers(0, self.size, size=n)

    def sample(self, n: int) -> ReplaySample:
        """``n`` transitions drawn uniformly with replacement from the stored ones."""
        idx = self.sample_indices(n)
        # Fancy indexing copies, so the tensors never alias the ring (safe to overwrite later).
        return ReplaySample(*(torch.from_numpy(getattr(self, k)[idx]) for k in _FIELDS))

    def state_dict(self) -> dict[str, Any]:
        """Stored transitions, pointer, size and generator state: enough for an exact resume."""
        state: dict[str, Any] = {k: getattr(self, k)[: self.size].copy() for k in _FIELDS}
        state.update(
            capacity=self.capacity,
            pointer=self.pointer,
            size=self.size,
            rng=self.rng.bit_generator.state,
        )
        return state

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore what :meth:`state_dict` gave; refuses a state of another capacity."""
        size = int(state["size"])
        if int(state["capacity"]) != self.capacity:
            raise ValueError(
                f"replay state has capacity {state['capacity']}, this buffer {self.capacity}"
            )
        arrays: dict[str, NDArray[np.float32]] = {}
        for k in _FIELDS:
            arr = np.asarray(state[k], dtype=np.float32)
            want = getattr(self, k)[:size].shape
            if arr.shape != want:
                raise ValueError(f"replay state {k!r} has shape {arr.shape}, expected {want}")
            arrays[k] = arr
        for k, arr in arrays.items():
            buf = getattr(self, k)
            buf[:size] = arr
            buf[size:] = 0.0
        self.pointer = int(state["pointer"])
        self.size = size
        self.rng.bit_generator.state = state["rng"]
