"""Particle kinds and cell states, shared by the world, the trajectory files and the plots.

One definition, so a file written by ``crestrl.io`` and an array of ``crestrl.world`` can never
disagree on what 0, 1 and 2 mean.
"""

from typing import Final

# Particle kinds: NC cells first (leaders, then followers), then the fixed placode cells.
#: Particle kind of a leader cell.
LEADER: Final = 0
#: Particle kind of a follower cell.
FOLLOWER: Final = 1
#: Particle kind of a (fixed) placode cell.
PLACODE: Final = 2

# Cell states. Placodes, which never move, are kept ARRIVED (fixed targets).
#: Cell state: moving.
MOVING: Final = 0
#: Cell state: arrived (and, under arrival.rule 'stay' or 'chain', held where it touched).
ARRIVED: Final = 1
#: Cell state: arrived and removed from the box (arrival.rule 'remove').
REMOVED: Final = 2

# One palette for every picture of the package (figures, snapshots, the env renderer, videos):
# matplotlib's tab10 red, blue and green, so a leader is the same colour in a report figure and
# in the video beside it.
#: The colour of each particle kind in every picture, as a hex string.
KIND_COLOURS: Final = {LEADER: "#d62728", FOLLOWER: "#1f77b4", PLACODE: "#2ca02c"}


def kind_rgb(kind: int) -> tuple[int, int, int]:
    """The colour of a particle kind as 8-bit (r, g, b)."""
    h = KIND_COLOURS[kind]
    return int(h[1:3], 16), int(h[3:5], 16), int(h[5:7], 16)
