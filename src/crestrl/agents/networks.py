"""Actor and critic networks (paper section 2.3 and Fig. 3).

Both are multilayer perceptrons with ReLU hidden layers (paper: 64-128-64) and He initialisation.
The actor maps a state (B, obs_dim) to a raw action; :meth:`Actor.to_direction` turns the raw
action into the force direction the cell applies and :meth:`Actor.to_critic_input` into what the
critic sees. The critic is Q(s, a) on the concatenated input, one scalar per row.

Parameters are created on the meta device and then initialised from an explicit
:class:`torch.Generator` when one is given, so building a network neither reads nor advances
torch's global random state, and two networks built from equal generators are identical.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Literal

import torch
from torch import nn

from crestrl.actions import UNIT_EPS, angle_to_psi

__all__ = ["ActionKind", "Actor", "Critic", "mlp"]

#: What an actor outputs: one angle value or a 2-D direction (docs/model/agents.md 2.9).
ActionKind = Literal["angle", "direction"]

# Output layers start small (uniform +-3e-3, Lillicrap et al. 2016, the DDPG paper): the tanh of
# the angle actor starts unsaturated and every Q starts near 0. The paper only says "He init".
_OUT_INIT = 3e-3


def mlp(
    sizes: Sequence[int],
    activation: type[nn.Module] = nn.ReLU,
    *,
    out_init: float | None = None,
    generator: torch.Generator | None = None,
) -> nn.Sequential:
    """Linear layers ``sizes[0] -> sizes[1] -> ... -> sizes[-1]`` with ``activation`` between.

    No activation follows the last layer. Every layer but the last gets He initialisation
    (kaiming normal, fan_in, ReLU gain: weight std sqrt(2 / fan_in)) and zero bias. The last
    layer gets weights and bias uniform in +-``out_init``, or, for ``out_init=None``, torch's
    default for ``nn.Linear`` (uniform in +-1 / sqrt(fan_in)).
    """
    if len(sizes) < 2 or any(s < 1 for s in sizes):
        raise ValueError(f"mlp sizes {list(sizes)} need at least two positive entries")
    layers: list[nn.Module] = []
    n = len(sizes) - 1
    for i in range(n):
        layers.append(nn.Linear(sizes[i], sizes[i + 1], device="meta"))
        if i < n - 1:
            layers.append(activation())
    net = nn.Sequential(*layers).to_empty(device="cpu")
    linears = [m for m in net if isinstance(m, nn.Linear)]
    with torch.no_grad():
        for layer in linears[:-1]:
            nn.init.kaiming_normal_(
                layer.weight, mode="fan_in", nonlinearity="relu", generator=generator
            )
            nn.init.zeros_(layer.bias)
        last = linears[-1]
        bound = out_init if out_init is not None else 1.0 / math.sqrt(last.in_features)
        nn.init.uniform_(last.weight, -bound, bound, generator=generator)
        nn.init.uniform_(last.bias, -bound, bound, generator=generator)
    return net


class Actor(nn.Module):
    """Deterministic policy mu(s).

    ``action="angle"`` (paper): one tanh output a in [-1, 1], force angle psi = pi (a + 1) in
    [0, 2 pi]; the critic sees a. ``action="direction"``: two linear outputs u, force direction
    u / |u|; the critic sees the unit vector, so Q does not depend on the arbitrary length |u|.
    """

    def __init__(
        self,
        obs_dim: int,
        action: ActionKind,
        hidden: Sequence[int] = (64, 128, 64),
        *,
        generator: torch.Generator | None = None,
    ) -> None:
        super().__init__()
        if action not in ("angle", "direction"):
            raise ValueError(f"action {action!r}: choose 'angle' or 'direction'")
        self.obs_dim = int(obs_dim)
        self.action: ActionKind = action
        self.raw_dim = 1 if action == "angle" else 2
        self.critic_dim = self.raw_dim
        # The direction head keeps torch's default init so |u| starts O(1): near u = 0 the
        # gradient of u / |u| grows like 1 / |u| and the first actor steps would be erratic.
        out_init = _OUT_INIT if action == "angle" else None
        self.net = mlp(
            [self.obs_dim, *hidden, self.raw_dim], out_init=out_init, generator=generator
        )

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        """Raw action: (B, 1) tanh output for "angle", (B, 2) linear output for "direction"."""
        out: torch.Tensor = self.net(obs)
        return torch.tanh(out) if self.action == "angle" else out

    def to_direction(self, raw: torch.Tensor) -> torch.Tensor:
        """Unit force directions (B, 2) from raw actions.

        The torch twin of :func:`crestrl.actions.action_to_direction`: angle gives
        (cos psi, sin psi) with psi = pi (a + 1) (``angle_to_psi``, paper section 2.3); direction
        gives u / |u|, and (0, 0), no force, where |u| <= UNIT_EPS, as the env reads such a vector.
        """
        if self.action == "angle":
            psi = angle_to_psi(raw[..., 0])
            return torch.stack((torch.cos(psi), torch.sin(psi)), dim=-1)
        norm = torch.linalg.vector_norm(raw, dim=-1, keepdim=True)
        unit = raw / norm.clamp_min(UNIT_EPS)
        return torch.where(norm > UNIT_EPS, unit, torch.zeros_like(raw))

    def to_critic_input(self, raw: torch.Tensor) -> torch.Tensor:
        """What Q(s, a) takes as a: a itself for "angle" (B, 1), the unit vector (B, 2) else."""
        return raw if self.action == "angle" else self.to_direction(raw)


class Critic(nn.Module):
    """Action-value Q(s, a) on the concatenated input [s, a]; returns shape (B,).

    Trained on the *replayed* actions (standard DDPG); the authors' code built it on the actor's
    own output instead, so it never saw the stored actions (docs/model/agents.md 2.9).
    """

    def __init__(
        self,
        obs_dim: int,
        act_dim: int,
        hidden: Sequence[int] = (64, 128, 64),
        *,
        generator: torch.Generator | None = None,
    ) -> None:
        super().__init__()
        self.obs_dim = int(obs_dim)
        self.act_dim = int(act_dim)
        self.net = mlp(
            [self.obs_dim + self.act_dim, *hidden, 1], out_init=_OUT_INIT, generator=generator
        )

    def forward(self, obs: torch.Tensor, act: torch.Tensor) -> torch.Tensor:
        """Q values (B,) for states (B, obs_dim) and critic-input actions (B, act_dim)."""
        q: torch.Tensor = self.net(torch.cat((obs, act), dim=-1))
        return q.squeeze(-1)
