"""``rgb_array`` frames of one box of a world, drawn with matplotlib's Agg canvas.

matplotlib is imported when the first renderer is built, not with the package, so importing
crestrl (which registers the Gymnasium env) stays cheap. No pyplot: a private ``Figure`` per
renderer keeps rendering free of global state and safe without a display.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from crestrl.kinds import KIND_COLOURS, PLACODE
from crestrl.world import ARRIVED, FOLLOWER, LEADER, REMOVED, World

__all__ = ["LazyRenderer", "Renderer"]

COLORS = {LEADER: KIND_COLOURS[LEADER], FOLLOWER: KIND_COLOURS[FOLLOWER]}
PLACODE_COLOR = KIND_COLOURS[PLACODE]


class Renderer:
    """Draws box ``b`` of a world: the chemical field as a heat map (C3a when enabled, else
    Sdf1), placodes in green, leaders in red, followers in blue, arrived cells that stay
    (rules 'stay' and 'chain') faded; removed cells are not drawn.

    Args:
        pixels: side of the square frame in pixels.
    """

    def __init__(self, pixels: int = 400) -> None:
        # Deferred imports: see the module docstring.
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure

        dpi = 100
        self.fig = Figure(figsize=(pixels / dpi, pixels / dpi), dpi=dpi)
        self.canvas = FigureCanvasAgg(self.fig)
        self.ax = self.fig.add_axes((0.0, 0.0, 1.0, 1.0))
        self._image: Any = None
        self._collections: list[Any] = []
        self._text: Any = None

    def draw(self, world: World, b: int = 0) -> NDArray[np.uint8]:
        """The frame of box ``b``, (H, W, 3) uint8."""
        from matplotlib.collections import EllipseCollection

        cfg = world.config
        size = cfg.box.size
        field = world.c3a[b] if world.c3a is not None else world.sdf1
        top = cfg.c3a.source_value if world.c3a is not None else cfg.sdf1.source_value
        ax = self.ax
        if self._image is None:
            ax.set_xlim(0.0, size)
            ax.set_ylim(0.0, size)
            ax.set_aspect("equal")
            ax.set_axis_off()
            self._image = ax.imshow(
                field, origin="lower", extent=(0.0, size, 0.0, size), cmap="viridis"
            )
            ax.plot([0, size, size, 0, 0], [0, 0, size, size, 0], color="black", lw=2)
            # Bottom left: the top row is where placodes sit in the 3.3 scenario.
            self._text = ax.text(0.02 * size, 0.02 * size, "", color="white", fontsize=9)
        # A square root stretches the faint far field, where the cells spend most of their time.
        self._image.set_clim(0.0, float(np.sqrt(top)))
        self._image.set_data(np.sqrt(np.clip(field, 0.0, None)))
        for c in self._collections:
            c.remove()
        self._collections = []

        nc = world.n_cells
        pos = world.positions[b]
        states = world.states[b]
        shown = np.flatnonzero(states[:nc] != REMOVED)
        colors = [COLORS[int(world.kinds[i])] for i in shown]
        alpha = np.where(states[shown] == ARRIVED, 0.45, 1.0)
        rgba = [_rgba(c, a) for c, a in zip(colors, alpha, strict=True)]
        for offsets, diam, faces in (
            (world.placode_positions, cfg.placodes.diameter, [PLACODE_COLOR]),
            (pos[shown], cfg.cells.diameter, rgba),
        ):
            if len(offsets) == 0:
                continue
            coll = EllipseCollection(
                widths=diam,
                heights=diam,
                angles=0.0,
                units="xy",
                offsets=offsets,
                offset_transform=ax.transData,
                facecolors=faces,
                edgecolors="black",
                linewidths=0.5,
            )
            ax.add_collection(coll)
            self._collections.append(coll)
        arrived = int((world.arrival_step[b] >= 0).sum())
        self._text.set_text(f"step {int(world.step_count[b])}  arrived {arrived}/{nc}")

        self.canvas.draw()
        return np.asarray(self.canvas.buffer_rgba())[..., :3].copy()

    def close(self) -> None:
        self.fig.clear()
        self._image = None
        self._collections = []


class LazyRenderer:
    """A :class:`Renderer` built on the first frame, so an env that never renders never
    imports matplotlib; ``close`` drops it."""

    def __init__(self) -> None:
        self._renderer: Renderer | None = None

    def draw(self, world: World, b: int = 0) -> NDArray[np.uint8]:
        if self._renderer is None:
            self._renderer = Renderer()
        return self._renderer.draw(world, b)

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None


def _rgba(color: str, alpha: float) -> tuple[float, float, float, float]:
    from matplotlib.colors import to_rgba

    r, g, bl, _ = to_rgba(color)
    return (r, g, bl, float(alpha))
