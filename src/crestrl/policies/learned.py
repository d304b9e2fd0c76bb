"""Learned policies behind the same :class:`~crestrl.policies.Policy` protocol as the rules.

A :class:`LearnedPolicy` turns the world's sensing into each cell type's observation (the env
task functions, so it sees exactly what the agent saw in training) and asks that type's actor
for a deterministic direction. Cell types without a learner follow the agent-based rule.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
from numpy.typing import NDArray

from crestrl.agents.ddpg import DDPG
from crestrl.config import Config
from crestrl.envs import task
from crestrl.policies.rules import rule_directions
from crestrl.world import Sensing, cell_weights

__all__ = ["LearnedPolicy"]


class LearnedPolicy:
    """Deterministic directions mu(s) of one shared actor per cell type (paper 3.2, 3.3).

    Args:
        config: the scenario the policy acts in (its observation features).
        agents: ``{"leader": DDPG, "follower": DDPG}``; a missing type follows the rule
            unit((1 - w) g_sdf1 + w g_c3a).
        target: act with the target actor (the Polyak average) instead of the online one.
    """

    name = "learned"

    def __init__(self, config: Config, agents: Mapping[str, DDPG], *, target: bool = False):
        self.config = config
        self.groups = task.feature_groups(config)
        self.agents = dict(agents)
        self.target = target
        self.w_local = cell_weights(config)

    def reset(self, world: int, rng: np.random.Generator) -> None:
        """Nothing to reset: the actors act without noise."""
        del world, rng  # deterministic

    def directions_for(self, group: str, obs: NDArray[np.float32]) -> NDArray[np.float64]:
        """Directions (M, 2) of ``group``'s actor for observations (M, D)."""
        agent = self.agents[group]
        if self.target:
            return agent.policy_directions(obs, target=True)
        return agent.policy_directions(obs)

    def act(self, observations: Sensing) -> NDArray[np.float64]:
        """The actors' directions (B, N, 2) for every learning cell type, the agent-based rule for
        the others.
        """
        s = observations
        out = rule_directions(s, self.w_local)
        obs = task.observe_groups(s, self.groups, self.config.box.size)
        for g in self.groups:
            if g.name in self.agents:
                o = obs[g.name]
                b, n, d = o.shape
                out[:, g.cells] = self.directions_for(g.name, o.reshape(b * n, d)).reshape(b, n, 2)
        return out
