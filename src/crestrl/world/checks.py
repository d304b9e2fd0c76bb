"""Checks on a world's state that every stepping loop (simulation, training) runs."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from crestrl.errors import CrestrlError
from crestrl.world.world import World

__all__ = ["check_state"]


def check_state(world: World, episode_of: Callable[[int], int]) -> None:
    """Stop with a clear error when a world's state has blown up: a position or velocity that
    is not finite, or a cell further than one box size outside the box (the contact forces
    cannot send it there unless the integration has gone unstable). ``episode_of(b)`` names
    the episode of world ``b``."""
    size = world.config.box.size
    pos, vel = world.positions, world.velocities
    # Fast path, one reduction each (max propagates NaN): every step of a simulation calls it.
    if np.abs(pos - size / 2).max() <= 1.5 * size and np.abs(vel).max() < np.inf:
        return
    bad = ~(np.isfinite(pos).all(axis=(1, 2)) & np.isfinite(vel).all(axis=(1, 2)))
    bad |= (np.abs(pos - size / 2) > 1.5 * size).any(axis=(1, 2))
    if bad.any():
        b = int(np.flatnonzero(bad)[0])
        worst = float(np.nanmax(np.abs(np.nan_to_num(pos[b], nan=np.inf))))
        raise CrestrlError(
            f"episode {episode_of(b)} blew up at step {int(world.step_count[b])}: a cell "
            f"reached |x| = {worst:.3g} in a box of size {size:g}; the integration is "
            f"unstable for physics.dt = {world.config.physics.dt:g} with these contact forces "
            "(physics.repulsion_*, physics.contact_mass); use a smaller physics.dt"
        )
