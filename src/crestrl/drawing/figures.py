"""Figures drawn with matplotlib (Agg backend; no display needed)."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from numpy.typing import NDArray

from crestrl.io.atomic import atomic_path
from crestrl.io.trajectory import PLACODE, REMOVED, Trajectory
from crestrl.kinds import KIND_COLOURS as COLOURS


def field_image(ax: Axes, field: NDArray[np.float64], box: float, *, cmap: str = "viridis") -> None:
    """The field C[iy, ix] as a heat map over [0, box]^2."""
    im = ax.imshow(field, origin="lower", extent=(0, box, 0, box), cmap=cmap)
    ax.figure.colorbar(im, ax=ax, fraction=0.046, pad=0.04)
    ax.set_xlim(0, box)
    ax.set_ylim(0, box)
    ax.set_aspect("equal")


def direction_map(
    ax: Axes, points: NDArray[np.float64], directions: NDArray[np.float64], title: str
) -> None:
    """Unit force directions at grid points (Fig. 4A/B)."""
    ax.quiver(
        points[:, 0], points[:, 1], directions[:, 0], directions[:, 1], angles="xy", color="c"
    )
    ax.set_title(title)
    ax.set_aspect("equal")


def arrival_histogram(
    ax: Axes, samples: Sequence[tuple[str, Sequence[float]]], *, bins: int = 40
) -> None:
    """Histograms of arrival steps (Fig. S1), one per labelled sample."""
    values = [np.asarray(v, dtype=float) for _, v in samples]
    hi = max((v.max() for v in values if v.size), default=1.0)
    edges = np.linspace(0, hi, bins + 1)
    for (label, _), v in zip(samples, values, strict=True):
        mean = v.mean() if v.size else float("nan")
        ax.hist(v, bins=list(edges), alpha=0.55, label=f"{label} (mean {mean:.1f})")
    ax.set_xlabel("steps to reach the placode")
    ax.set_ylabel("episodes")
    ax.legend()


def trajectory_paths(ax: Axes, traj: Trajectory, title: str = "") -> None:
    """Paths of every NC cell over the run, placodes as green disks, last frame drawn."""
    for i, kind in enumerate(traj.kinds):
        if kind == PLACODE:
            continue
        visible = traj.states[:, i] != REMOVED
        path = traj.positions[visible, i]
        ax.plot(path[:, 0], path[:, 1], lw=0.8, color=COLOURS[int(kind)], alpha=0.7)
    last = traj.positions[-1]
    for i, kind in enumerate(traj.kinds):
        if kind != PLACODE and traj.states[-1, i] == REMOVED:
            continue
        ax.add_patch(
            plt.Circle(tuple(last[i]), traj.diameters[i] / 2, color=COLOURS[int(kind)], alpha=0.8)
        )
    ax.set_xlim(0, traj.box)
    ax.set_ylim(0, traj.box)
    ax.set_aspect("equal")
    ax.set_title(title)


def new_figure(ncols: int, *, width: float = 5.0, height: float = 4.6) -> tuple[Figure, list[Axes]]:
    """A figure of ``ncols`` axes side by side, each ``width`` x ``height`` inches."""
    fig, axes = plt.subplots(1, ncols, figsize=(width * ncols, height), squeeze=False)
    return fig, list(axes[0])


def save_png(fig: Figure, path: Path, *, dpi: int = 110) -> Path:
    """Write ``fig`` to ``path`` as a PNG, atomically (a reader never sees half a file), and
    close it."""
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=dpi, format="png")
    plt.close(fig)
    return path
