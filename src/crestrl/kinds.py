"""Particle kinds and cell states, shared by the world, the trajectory files and the plots.

One definition, so a file written by ``crestrl.io`` and an array of ``crestrl.world`` can never
disagree on what 0, 1 and 2 mean.
"""

from typing import Final

# Particle kinds: NC cells first (leaders, then followers), then the fixed placode cells.
LEADER: Final = 0
FOLLOWER: Final = 1
PLACODE: Final = 2

# Cell states. Placodes, which never move, are kept ARRIVED (fixed targets).
MOVING: Final = 0
ARRIVED: Final = 1
REMOVED: Final = 2
