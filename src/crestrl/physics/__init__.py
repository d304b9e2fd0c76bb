"""Particle physics of the paper's section 2.1: forces, contact search and the integrator.

Knows nothing of fields, worlds or RL. ``forces`` is the readable NumPy reference,
``kernels`` the compiled cell-list version tested equal to it (the compiled kernel has the
plain name, its reference the same name with ``_reference``).
"""

from crestrl.physics.forces import (
    contact_acceleration_reference,
    damping,
    pair_repulsion_dense,
    repulsion_magnitude,
    self_driven,
    wall_repulsion,
)
from crestrl.physics.integrate import final_kick, half_kick_drift
from crestrl.physics.kernels import contact_acceleration

__all__ = [
    "contact_acceleration",
    "contact_acceleration_reference",
    "damping",
    "final_kick",
    "half_kick_drift",
    "pair_repulsion_dense",
    "repulsion_magnitude",
    "self_driven",
    "wall_repulsion",
]
