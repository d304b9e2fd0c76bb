"""The square node grid that carries the chemical fields.

The paper (Zhang et al., eq. 9) discretises the 10 x 10 box with nodes every 0.1, i.e.
101 x 101 nodes including both walls. Array convention used throughout :mod:`crestrl.fields`:
``C[iy, ix]`` with ``x = ix * spacing`` and ``y = iy * spacing``; the flat index of a node is
``iy * n + ix`` (C order), which is what :meth:`Grid.disk_nodes` returns and what the diffusion
kernels accept as held nodes.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

from crestrl.errors import ConfigError

__all__ = ["Grid"]

# Tolerance for "is size/spacing an integer" and "is a node inside the disk": far below the
# spacing, far above the rounding error of x = ix * spacing.
_TOL = 1e-9


@dataclass(frozen=True)
class Grid:
    """A square grid of ``n x n`` nodes covering ``[0, size]^2`` with node distance ``spacing``.

    Attributes:
        size: side length of the box (the paper uses 10).
        spacing: node distance dx = dy (the paper uses 0.1).
    """

    size: float = 10.0
    spacing: float = 0.1

    def __post_init__(self) -> None:
        # Validate eagerly so a bad grid fails where it is made, not deep inside a kernel.
        _ = self.n

    @property
    def n(self) -> int:
        """Nodes per side, ``round(size / spacing) + 1`` (101 for the paper's grid)."""
        size, spacing = float(self.size), float(self.spacing)
        if not (math.isfinite(size) and math.isfinite(spacing)) or size <= 0 or spacing <= 0:
            raise ConfigError(
                f"grid: size and spacing must be positive and finite (size={size}, "
                f"spacing={spacing})"
            )
        cells = size / spacing
        if abs(cells - round(cells)) > _TOL:
            raise ConfigError(
                f"grid: size/spacing = {cells:.12g} must be an integer (size={size}, "
                f"spacing={spacing})"
            )
        return round(cells) + 1

    @property
    def coords(self) -> npt.NDArray[np.float64]:
        """Node coordinates along one axis, shape ``(n,)``: ``ix * spacing``."""
        return np.arange(self.n, dtype=np.float64) * self.spacing

    @property
    def shape(self) -> tuple[int, int]:
        """Shape ``(n, n)`` of a field array ``C[iy, ix]``."""
        n = self.n
        return (n, n)

    def zeros(self, dtype: npt.DTypeLike = np.float64) -> npt.NDArray[Any]:
        """A C-contiguous zero field of shape ``(n, n)``."""
        return np.zeros(self.shape, dtype=dtype)

    def disk_nodes(self, center: npt.ArrayLike, radius: float) -> npt.NDArray[np.int64]:
        """Flat indices ``iy * n + ix`` of the nodes within ``radius`` of ``center``.

        A node counts when its distance is ``<= radius + 1e-9``, so nodes exactly on the circle
        are included despite rounding. Only the disk's bounding box is scanned. Nodes outside
        the box are simply absent; the result may be empty.

        Args:
            center: ``(2,)`` point ``(x, y)``.
            radius: disk radius (sources in the paper have radius 0.25).

        Returns:
            Sorted ``int64`` array of shape ``(K,)``.
        """
        cx, cy = (float(v) for v in np.asarray(center, dtype=np.float64).reshape(2))
        radius = float(radius)
        if not radius >= 0:
            raise ConfigError(f"grid: disk radius must be >= 0 (radius={radius})")
        n, h = self.n, float(self.spacing)
        reach = radius + _TOL
        ix0 = max(0, math.ceil((cx - reach) / h - _TOL))
        ix1 = min(n - 1, math.floor((cx + reach) / h + _TOL))
        iy0 = max(0, math.ceil((cy - reach) / h - _TOL))
        iy1 = min(n - 1, math.floor((cy + reach) / h + _TOL))
        if ix0 > ix1 or iy0 > iy1:
            return np.empty(0, dtype=np.int64)
        ix = np.arange(ix0, ix1 + 1, dtype=np.int64)
        iy = np.arange(iy0, iy1 + 1, dtype=np.int64)
        dx = ix * h - cx
        dy = iy * h - cy
        inside = dy[:, None] ** 2 + dx[None, :] ** 2 <= reach * reach
        jy, jx = np.nonzero(inside)
        return (iy[jy] * n + ix[jx]).astype(np.int64)

    def source_table(self, centers: npt.ArrayLike, radius: float) -> npt.NDArray[np.int64]:
        """Held nodes of several disk sources, one row per source, padded with ``-1``.

        Args:
            centers: ``(S, 2)`` source centres.
            radius: common disk radius.

        Returns:
            ``int64`` array of shape ``(S, K)`` with ``K >= 1`` the largest node count; row
            ``s`` lists the flat indices of source ``s`` followed by ``-1`` entries. This is
            the ``table`` argument of :func:`crestrl.fields.kernels.diffuse_others`.
        """
        pts = np.asarray(centers, dtype=np.float64).reshape(-1, 2)
        rows = [self.disk_nodes(p, radius) for p in pts]
        width = max([1, *(len(r) for r in rows)])
        table = np.full((len(rows), width), -1, dtype=np.int64)
        for s, r in enumerate(rows):
            table[s, : len(r)] = r
        return table

    def weights(self) -> npt.NDArray[np.float64]:
        """Trapezoid weights of shape ``(n, n)``: 1 inside, 1/2 on edges, 1/4 on corners."""
        w1 = np.ones(self.n, dtype=np.float64)
        w1[0] = w1[-1] = 0.5
        return np.outer(w1, w1)

    def integrate(self, C: npt.ArrayLike) -> float:
        """Trapezoid-rule integral of a field ``C[iy, ix]`` of shape ``(n, n)`` over the box.

        With mirrored ghost nodes the FTCS update of eq. 9 changes this weighted sum by
        exactly zero (the edge half-weights cancel the mirrored fluxes), so it is the total
        amount of chemical that zero-flux walls conserve.
        """
        field = np.asarray(C, dtype=np.float64)
        if field.shape != self.shape:
            raise ConfigError(f"grid: field shape {field.shape} does not match grid {self.shape}")
        return float(np.sum(self.weights() * field) * self.spacing**2)
