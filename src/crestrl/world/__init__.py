"""The RL-free simulation world: cells, placodes, fields, one ``step``, arrival."""

from crestrl.world.checks import check_state
from crestrl.world.world import (
    ARRIVED,
    FOLLOWER,
    LEADER,
    MOVING,
    PLACODE,
    REMOVED,
    Sensing,
    StepResult,
    World,
    cell_weights,
    sdf1_field,
)

__all__ = [
    "ARRIVED",
    "FOLLOWER",
    "LEADER",
    "MOVING",
    "PLACODE",
    "REMOVED",
    "Sensing",
    "StepResult",
    "World",
    "cell_weights",
    "check_state",
    "sdf1_field",
]
