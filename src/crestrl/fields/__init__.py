"""Diffusing chemical fields on the node grid (Zhang et al., eq. 9).

The box ``[0, 10]^2`` carries nodes every 0.1 (:class:`Grid`, 101 x 101 nodes). Fields are
``C[iy, ix]`` arrays of shape ``(n, n)``; flat node indices are ``iy * n + ix``. They evolve by
the explicit FTCS scheme of eq. 9 with zero-flux (mirror) or absorbing walls, optional linear
decay, and disk sources whose nodes are held at a value C0.

* :mod:`~crestrl.fields.grid`: :class:`Grid` (nodes, disk sources, conserved total).
* :mod:`~crestrl.fields.diffusion`: readable NumPy reference of eq. 9 and the stability check.
* :mod:`~crestrl.fields.kernels`: numba kernels equal to the reference to rounding: one field,
  one field per cell held at all *other* cells' sources, and a batch of worlds.
* :mod:`~crestrl.fields.ftcs`: the building blocks those kernels and the nested ones share.
* :mod:`~crestrl.fields.gradient`: gradients at arbitrary points, unit vectors, ring estimate.
"""

from crestrl.fields.diffusion import (
    BOUNDARIES,
    check_boundary,
    check_stability,
    diffuse_reference,
    ftcs_step_reference,
    stability_number,
)
from crestrl.fields.gradient import (
    gradient_at_each_reference,
    gradient_at_reference,
    interpolate,
    nodal_gradient,
    ring_gradient,
    unit,
)
from crestrl.fields.grid import Grid
from crestrl.fields.kernels import (
    diffuse,
    diffuse_batch,
    diffuse_others,
    diffuse_sources,
    gradient_at,
    gradient_at_each,
)

__all__ = [
    "BOUNDARIES",
    "Grid",
    "check_boundary",
    "check_stability",
    "diffuse",
    "diffuse_batch",
    "diffuse_others",
    "diffuse_reference",
    "diffuse_sources",
    "ftcs_step_reference",
    "gradient_at",
    "gradient_at_each",
    "gradient_at_each_reference",
    "gradient_at_reference",
    "interpolate",
    "nodal_gradient",
    "ring_gradient",
    "stability_number",
    "unit",
]
