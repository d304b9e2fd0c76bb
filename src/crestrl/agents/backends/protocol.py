"""What a DDPG learner holds and the interface through which its backends compute.

:class:`LearnerState` is the learner's whole trainable state as one explicit value: the actor mu,
the critic Q, their target copies mu' and Q' and the two Adam optimisers. A :class:`Backend`
does the work on such a value -- acting, one update, state in and out -- and
:class:`crestrl.agents.ddpg.DDPG` makes one backend call per operation. Two backends exist, side
by side in this package: ``TorchBackend`` (:mod:`crestrl.agents.backends.torch_backend`, the
readable reference) and ``NumbaBackend`` (:mod:`crestrl.agents.backends.numba_backend`, the same
arithmetic compiled); ``DDPGConfig.backend`` picks one.
"""

from __future__ import annotations

import copy
import dataclasses
from typing import Any, NamedTuple, Protocol

import numpy as np
import torch
from numpy.typing import NDArray

from crestrl.agents.networks import Actor, Critic
from crestrl.config import DDPGConfig

__all__ = ["LOG_KEYS", "Backend", "Batch", "LearnerState", "Logs"]

F32 = NDArray[np.float32]
F64 = NDArray[np.float64]

#: Scalar logs of one update: losses/critic, losses/actor, values/q_mean, values/target_mean.
Logs = dict[str, float]
#: The keys of :data:`Logs`, in the order the training logs write them.
LOG_KEYS = ("losses/critic", "losses/actor", "values/q_mean", "values/target_mean")
#: The parts of a checkpoint that a :class:`LearnerState` writes and reads, in this order.
STATE_KEYS = ("actor", "critic", "actor_target", "critic_target", "actor_opt", "critic_opt")


class Batch(NamedTuple):
    """A minibatch: rows ``rows`` (B,) of five float32 transition arrays (a replay ring or the
    minibatch itself with ``rows = arange(B)``), so a backend can gather without copies."""

    obs: F32  # (N, obs_dim)
    act: F32  # (N, act_dim), the critic-input action
    reward: F32  # (N,)
    next_obs: F32  # (N, obs_dim)
    discount: F32  # (N,), gamma^k or 0 at termination
    rows: NDArray[np.int64]  # (B,)


@dataclasses.dataclass(eq=False)
class LearnerState:
    """Networks, target networks and Adam optimisers of one learner (paper Fig. 3).

    The learning rates live in the optimisers' parameter groups, as torch keeps them, so a
    checkpoint carries them and both backends read them from there.
    """

    actor: Actor
    critic: Critic
    actor_target: Actor
    critic_target: Critic
    actor_opt: torch.optim.Adam
    critic_opt: torch.optim.Adam

    @classmethod
    def build(cls, obs_dim: int, config: DDPGConfig, generator: torch.Generator) -> LearnerState:
        """Fresh networks initialised from ``generator``, targets equal to them, fresh Adam."""
        actor = Actor(obs_dim, config.action, config.hidden, generator=generator)
        # With time_input the critic's state has one more column: the time left.
        critic = Critic(
            obs_dim + int(config.time_input), actor.critic_dim, config.hidden, generator=generator
        )
        return cls(
            actor=actor,
            critic=critic,
            actor_target=copy.deepcopy(actor).requires_grad_(False),
            critic_target=copy.deepcopy(critic).requires_grad_(False),
            # fused: one kernel per optimiser step instead of a dozen small ops per tensor.
            actor_opt=torch.optim.Adam(actor.parameters(), lr=config.actor_lr, fused=True),
            critic_opt=torch.optim.Adam(critic.parameters(), lr=config.critic_lr, fused=True),
        )

    def state_dict(self) -> dict[str, Any]:
        """The six state dicts, keyed by :data:`STATE_KEYS` (tensors shared, not copied)."""
        return {k: getattr(self, k).state_dict() for k in STATE_KEYS}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Load the six entries of :meth:`state_dict` (the optimisers' from copies)."""
        for k in ("actor", "critic", "actor_target", "critic_target"):
            getattr(self, k).load_state_dict(state[k])
        for k in ("actor_opt", "critic_opt"):
            getattr(self, k).load_state_dict(copy.deepcopy(state[k]))

    def set_learning_rates(self, actor_lr: float, critic_lr: float) -> None:
        """Change both Adam learning rates; keeps their moments."""
        for group in self.actor_opt.param_groups:
            group["lr"] = float(actor_lr)
        for group in self.critic_opt.param_groups:
            group["lr"] = float(critic_lr)


class Backend(Protocol):
    """Who computes for a learner: acting, one update, state in and out, over one state."""

    state: LearnerState

    def raw_actions(self, obs: F32, target: bool) -> F32:
        """Raw actions (B, raw_dim) of the online (or target) actor for obs (B, obs_dim)."""
        ...

    def directions(self, raw: F32) -> F64:
        """Unit force directions (B, 2) of raw actions (Actor.to_direction)."""
        ...

    def critic_input(self, raw: F32) -> F32:
        """Critic-input actions (B, critic_dim) of raw actions (Actor.to_critic_input)."""
        ...

    def rotate(self, u: F32, angle: F64) -> F32:
        """Rows of u (B, 2) turned counter-clockwise by angle (B,) radians."""
        ...

    def update(self, batch: Batch) -> Logs:
        """One DDPG update (critic, actor, soft targets) on ``batch``; its logs."""
        ...

    def state_dict(self) -> dict[str, Any]:
        """State out: the :data:`STATE_KEYS` entries of a checkpoint."""
        ...

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """State in: restore what :meth:`state_dict` gave (either backend's)."""
        ...
