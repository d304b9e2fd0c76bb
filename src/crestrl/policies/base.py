"""The one small interface every policy implements, rule-based or learned."""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray

from crestrl.world import Sensing


@runtime_checkable
class Policy(Protocol):
    """Maps what the cells sense to one force direction per NC cell.

    ``act`` takes the batched :class:`~crestrl.world.Sensing` of B worlds and returns
    directions (B, N, 2); a zero row means "no self-driven force". ``reset(world, rng)`` is
    called whenever world ``world`` starts an episode, with that episode's own generator, so a
    stochastic policy is reproducible per episode whatever ran before or beside it.
    """

    name: str

    def reset(self, world: int, rng: np.random.Generator) -> None:
        """Start an episode in world ``world`` with that episode's own generator."""
        ...

    def act(self, observations: Sensing) -> NDArray[np.float64]:
        """Force directions (B, N, 2) for the batched sensing; a zero row: no self-driven force."""
        ...
