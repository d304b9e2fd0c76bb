"""The reference learner backend: torch modules and autograd (``DDPGConfig.backend = "torch"``).

:class:`TorchBackend` implements :class:`crestrl.agents.backends.protocol.Backend` on a
:class:`~crestrl.agents.backends.protocol.LearnerState`, with the update of the paper's Fig. 3
written out readably: :func:`td_target` for the critic, the deterministic policy gradient for
the actor and the soft target updates of eq. 14 (:func:`soft_update`). Its compiled twin is
:class:`crestrl.agents.backends.numba_backend.NumbaBackend`.
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

import numpy as np
import torch
from numpy.typing import NDArray
from torch import nn

from crestrl.agents.backends.protocol import Batch, LearnerState, Logs
from crestrl.config import DDPGConfig

__all__ = ["TorchBackend", "soft_update", "td_target"]


# ----------------------------------------------------------------------------- pure functions


def td_target(reward: torch.Tensor, discount: torch.Tensor, next_q: torch.Tensor) -> torch.Tensor:
    """Critic regression target y = r + discount * Q'(s', mu'(s')) (paper Fig. 3).

    The paper writes y_i = r_i + gamma Q'(s_{i+1}, mu'(s_{i+1})); ``discount`` generalises gamma
    per transition: 0 at termination (y = r), gamma^k for a non-terminal decision held k steps
    (a truncated episode bootstraps like any other). All three arguments share one shape.
    """
    return reward + discount * next_q


def _paired_tensors(target: nn.Module, source: nn.Module) -> Iterator[tuple[Any, Any]]:
    t_items = [*target.named_parameters(), *target.named_buffers()]
    s_items = [*source.named_parameters(), *source.named_buffers()]
    if [n for n, _ in t_items] != [n for n, _ in s_items]:
        raise ValueError("soft_update: target and source have different parameters/buffers")
    for (_, t), (_, s) in zip(t_items, s_items, strict=True):
        yield t, s


def _float_tensors(target: nn.Module, source: nn.Module) -> tuple[list[Any], list[Any]]:
    """The floating-point parameters and buffers of ``target`` and ``source``, paired."""
    pairs = [(t, s) for t, s in _paired_tensors(target, source) if t.is_floating_point()]
    return [t for t, _ in pairs], [s for _, s in pairs]


@torch.no_grad()
def soft_update(target: nn.Module, source: nn.Module, rate: float) -> None:
    """theta' <- theta' + rate (theta - theta') for every parameter and buffer, in place.

    This is the paper's eq. 14, theta' <- phi theta + (1 - phi) theta' with phi = ``rate``;
    rate 1 copies the source. Integer buffers (counters) cannot be mixed and are copied.
    """
    if not 0.0 <= rate <= 1.0:
        raise ValueError(f"soft update rate {rate} must lie in [0, 1]")
    for t, s in _paired_tensors(target, source):
        if t.is_floating_point():
            t.lerp_(s, rate)
        else:
            t.copy_(s)


# ----------------------------------------------------------------------------- helpers


def _rotate(u: NDArray[np.float32], angle: NDArray[np.float64]) -> NDArray[np.float32]:
    """Rotate the 2-D rows of u (B, 2) counter-clockwise by angle (B,) radians."""
    c, s = np.cos(angle), np.sin(angle)
    x, y = u[:, 0], u[:, 1]
    return np.stack((c * x - s * y, s * x + c * y), axis=-1).astype(np.float32)


# ----------------------------------------------------------------------------- the backend


class TorchBackend:
    """The reference backend: torch modules and autograd on a :class:`LearnerState`."""

    def __init__(self, state: LearnerState, config: DDPGConfig) -> None:
        self.state = state
        self.config = config
        self._soft_pairs = [
            _float_tensors(state.critic_target, state.critic),
            _float_tensors(state.actor_target, state.actor),
        ]

    def raw_actions(self, obs: NDArray[np.float32], target: bool) -> NDArray[np.float32]:
        """Raw actions (B, raw_dim) of the online (or target) actor for obs (B, obs_dim)."""
        actor = self.state.actor_target if target else self.state.actor
        with torch.no_grad():
            return actor(torch.from_numpy(obs)).numpy().astype(np.float32)

    def directions(self, raw: NDArray[np.float32]) -> NDArray[np.float64]:
        """Unit force directions (B, 2) of raw actions (``Actor.to_direction``)."""
        with torch.no_grad():
            return self.state.actor.to_direction(torch.from_numpy(raw)).numpy().astype(np.float64)

    def critic_input(self, raw: NDArray[np.float32]) -> NDArray[np.float32]:
        """Critic-input actions of raw actions (``Actor.to_critic_input``)."""
        with torch.no_grad():
            out = self.state.actor.to_critic_input(torch.from_numpy(raw))
        return out.numpy().astype(np.float32)

    def rotate(self, u: NDArray[np.float32], angle: NDArray[np.float64]) -> NDArray[np.float32]:
        """Rows of u (B, 2) turned counter-clockwise by angle (B,) radians."""
        return _rotate(u, angle)

    def update(self, batch: Batch) -> Logs:
        """One DDPG update on a minibatch (paper Fig. 3).

        1. critic: minimise mean (y - Q(s, a))^2 over the replayed (s, a), with
           y = r + discount Q'(s', mu'(s')) from the target networks (no gradient);
        2. actor: minimise -mean Q(s, mu(s)) (the deterministic policy gradient), plus
           direction_norm_penalty mean (|u| - 1)^2 for action "direction";
        3. soft target updates with rate phi = target_rate (eq. 14).
        """
        s, c = self.state, self.config
        obs, act, reward, next_obs, discount = (torch.from_numpy(x[batch.rows]) for x in batch[:5])
        # The actor sees the state without the critic's time column (time_input).
        d = s.actor.obs_dim
        with torch.no_grad():
            next_a = s.actor_target.to_critic_input(s.actor_target(next_obs[:, :d]))
            y = td_target(reward, discount, s.critic_target(next_obs, next_a))

        q = s.critic(obs, act)
        critic_loss = torch.nn.functional.mse_loss(q, y)
        _step(s.critic_opt, critic_loss, s.critic, c.grad_clip)

        # The critic is only a fixed function here: freezing it skips its weight gradients.
        s.critic.requires_grad_(False)
        try:
            raw = s.actor(obs[:, :d])
            actor_loss = -s.critic(obs, s.actor.to_critic_input(raw)).mean()
            if c.action == "direction" and c.direction_norm_penalty > 0:
                norm = torch.linalg.vector_norm(raw, dim=-1)
                actor_loss = actor_loss + c.direction_norm_penalty * ((norm - 1.0) ** 2).mean()
            _step(s.actor_opt, actor_loss, s.actor, c.grad_clip)
        finally:
            s.critic.requires_grad_(True)

        with torch.no_grad():
            for targets, sources in self._soft_pairs:  # eq. 14 as one foreach op per network
                torch._foreach_lerp_(targets, sources, c.target_rate)
        return {
            "losses/critic": float(critic_loss.item()),
            "losses/actor": float(actor_loss.item()),
            "values/q_mean": float(q.detach().mean().item()),
            "values/target_mean": float(y.mean().item()),
        }

    def state_dict(self) -> dict[str, Any]:
        """The checkpoint entries of the learner state (networks and optimisers)."""
        return self.state.state_dict()

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore a checkpoint of either backend."""
        self.state.load_state_dict(state)


def _step(opt: torch.optim.Optimizer, loss: torch.Tensor, module: nn.Module, clip: float) -> None:
    """Backpropagate ``loss``, clip the gradient norm of ``module`` (clip > 0), step ``opt``."""
    opt.zero_grad(set_to_none=True)
    loss.backward()
    if clip > 0:
        nn.utils.clip_grad_norm_(module.parameters(), clip)
    opt.step()
