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

# One palette for every picture of the package (figures, snapshots, the env renderer, videos):
# matplotlib's tab10 red, blue and green, so a leader is the same colour in a report figure and
# in the video beside it.
KIND_COLOURS: Final = {LEADER: "#d62728", FOLLOWER: "#1f77b4", PLACODE: "#2ca02c"}


def kind_rgb(kind: int) -> tuple[int, int, int]:
    """The colour of a particle kind as 8-bit (r, g, b)."""
    h = KIND_COLOURS[kind]
    return int(h[1:3], 16), int(h[3:5], 16), int(h[5:7], 16)
