"""Policies over the world's sensing: the agent-based model and baselines.

Learned actors (:mod:`crestrl.policies.learned`, which needs torch) implement the same
:class:`Policy` protocol.
"""

import numpy as np
from numpy.typing import NDArray

from crestrl.policies.base import Policy
from crestrl.policies.rules import GradientPolicy, RandomPolicy

__all__ = ["GradientPolicy", "Policy", "RandomPolicy", "make_policy"]


def make_policy(name: str, w_local: NDArray[np.float64]) -> Policy:
    """Build a rule policy by name: 'gradient' or 'random'."""
    if name == "gradient":
        return GradientPolicy(w_local)
    if name == "random":
        return RandomPolicy()
    raise ValueError(f"unknown policy {name!r}; choose gradient or random")
