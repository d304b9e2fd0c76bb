"""The agent-based model (the paper's "theoretical solution") and a random baseline."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from crestrl.actions import unit
from crestrl.world import Sensing

__all__ = ["GradientPolicy", "RandomPolicy", "gradient_directions", "rule_directions"]


def gradient_directions(
    sdf1: NDArray[np.float64],
    c3a: NDArray[np.float64],
    w_local: NDArray[np.float64],
    raw: NDArray[np.bool_] | None = None,
    sdf1_norm: NDArray[np.float64] | None = None,
    c3a_norm: NDArray[np.float64] | None = None,
) -> NDArray[np.float64]:
    """The agent-based rule unit((1 - w) g_sdf1 + w g_c3a) for cells (..., N).

    Args:
        sdf1, c3a: the unit gradient directions the cells sense, (..., N, 2).
        w_local: the cells' weights (N,), as in ``World.w_local``.
        raw: (..., N) cells that mix the raw gradients, |g| u, instead of the unit ones
            (``cue_mix = 'raw'``); their ``sdf1_norm`` and ``c3a_norm`` (..., N) are needed.
    """
    w = np.asarray(w_local, dtype=np.float64)[:, None]
    mixed = (1.0 - w) * sdf1 + w * c3a
    if raw is not None and np.any(raw):
        assert sdf1_norm is not None and c3a_norm is not None
        grads = (1.0 - w) * sdf1 * sdf1_norm[..., None] + w * c3a * c3a_norm[..., None]
        mixed = np.where(np.asarray(raw)[..., None], grads, mixed)
    return unit(mixed)


def rule_directions(
    s: Sensing, w_local: NDArray[np.float64], cells: slice | NDArray[np.int64] = slice(None)
) -> NDArray[np.float64]:
    """:func:`gradient_directions` of the NC cells ``cells`` of a sensing (B, n, 2), each
    mixing its cues as its kind's ``cue_mix`` says (``Sensing.raw_mix``)."""
    return gradient_directions(
        s.sdf1[:, cells],
        s.c3a[:, cells],
        np.asarray(w_local)[cells],
        s.raw_mix[:, cells],
        s.sdf1_norm[:, cells],
        s.c3a_norm[:, cells],
    )


class GradientPolicy:
    """Gradient following: every cell points along unit((1 - w) g_sdf1 + w g_c3a).

    ``g_sdf1`` and ``g_c3a`` are the *unit* gradient directions a cell senses and ``w`` its
    type's ``w_local``: a leader without CoA (w = 0) follows Sdf1 exactly, a follower (w = 1)
    its sensed C3a, a CoA leader (paper w_l = 0.3) the weighted sum of the two unit cues,
    renormalised. Weighting unit vectors rather than raw gradients mirrors the reward, which
    scores directions only; a kind with ``cue_mix = 'raw'`` weighs the raw gradients instead
    (docs/model/open-choices.md 2.19). Where the combination vanishes the cell has no drive.

    Args:
        w_local: per-cell weights (N,), usually ``World.w_local``.
    """

    name = "gradient"

    def __init__(self, w_local: NDArray[np.float64]) -> None:
        self.w_local = np.asarray(w_local, dtype=np.float64)

    def reset(self, world: int, rng: np.random.Generator) -> None:
        """Nothing to reset: the policy is deterministic."""
        del world, rng  # deterministic

    def act(self, observations: Sensing) -> NDArray[np.float64]:
        """Unit directions (B, N, 2) of the weighted unit gradients (zero where they cancel)."""
        return rule_directions(observations, self.w_local)


class RandomPolicy:
    """A uniformly random direction for every cell at every step (a lower bound).

    Each world draws from the generator of its current episode.
    """

    name = "random"

    def __init__(self) -> None:
        self._rngs: dict[int, np.random.Generator] = {}

    def reset(self, world: int, rng: np.random.Generator) -> None:
        """Use ``rng`` for world ``world`` until its next episode."""
        self._rngs[world] = rng

    def act(self, observations: Sensing) -> NDArray[np.float64]:
        """A uniformly random unit direction (B, N, 2) for every cell."""
        nb, nc = observations.positions.shape[:2]
        psi = np.zeros((nb, nc))
        for b in range(nb):
            rng = self._rngs.get(b)
            if rng is not None:
                psi[b] = rng.uniform(0.0, 2 * np.pi, size=nc)
        return np.stack([np.cos(psi), np.sin(psi)], axis=-1)
