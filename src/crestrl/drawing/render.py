"""``rgb_array`` frames of one box of a world, drawn with matplotlib's Agg canvas, and the
window of ``render_mode="human"``.

matplotlib is imported when the first renderer is built, not with the package, so importing
crestrl (which registers the Gymnasium env) stays cheap. Frames need no pyplot: a private
``Figure`` per renderer keeps them free of global state and safe without a display. Only the
human window (:class:`HumanWindow`) uses pyplot, with whatever backend matplotlib chose; with
no display that is Agg, which draws but shows nothing, and the window says so once.
"""

from __future__ import annotations

import logging
from typing import Any

import numpy as np
from numpy.typing import NDArray

from crestrl.kinds import KIND_COLOURS, PLACODE
from crestrl.world import ARRIVED, FOLLOWER, LEADER, REMOVED, World

__all__ = ["EnvView", "HumanWindow", "LazyRenderer", "Renderer", "interactive_backend"]

_log = logging.getLogger("crestrl.envs")

#: Largest side of a frame in pixels (as for the videos: crestrl.drawing.video.MAX_PIXELS).
MAX_PIXELS = 4096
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

        if not 1 <= pixels <= MAX_PIXELS:  # a frame is pixels^2 x 4 bytes, drawn at once
            raise ValueError(f"pixels must be in 1..{MAX_PIXELS}, got {pixels}")
        dpi = 100
        self.fig = Figure(figsize=(pixels / dpi, pixels / dpi), dpi=dpi)
        self.canvas = FigureCanvasAgg(self.fig)
        self.ax = self.fig.add_axes((0.0, 0.0, 1.0, 1.0))
        self._image: Any = None
        self._collections: list[Any] = []
        self._text: Any = None

    def draw(self, world: World, b: int = 0, *, cells: bool = True) -> NDArray[np.uint8]:
        """The frame of box ``b``, (H, W, 3) uint8; ``cells=False`` draws the field and the
        placodes only (a world before its first reset has no cells to show)."""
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
        shown = np.flatnonzero(states[:nc] != REMOVED) if cells else np.zeros(0, dtype=np.int64)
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
        self._text.set_text(
            f"step {int(world.step_count[b])}  arrived {arrived}/{nc}" if cells else "no episode"
        )

        self.canvas.draw()
        return np.asarray(self.canvas.buffer_rgba())[..., :3].copy()

    def close(self) -> None:
        """Release the drawing buffers."""
        self.fig.clear()
        self._image = None
        self._collections = []


class LazyRenderer:
    """A :class:`Renderer` built on the first frame, so an env that never renders never
    imports matplotlib; ``close`` drops it."""

    def __init__(self) -> None:
        self._renderer: Renderer | None = None

    def draw(self, world: World, b: int = 0, *, cells: bool = True) -> NDArray[np.uint8]:
        """The frame of world ``b``, building the renderer on first use."""
        if self._renderer is None:
            self._renderer = Renderer()
        return self._renderer.draw(world, b, cells=cells)

    def close(self) -> None:
        """Close the renderer, if one was built."""
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None


def interactive_backend() -> bool:
    """Whether matplotlib's current backend can show a window (not Agg, PDF, SVG, ...)."""
    import matplotlib

    backend = str(matplotlib.get_backend()).lower()
    try:
        from matplotlib.backends import BackendFilter, backend_registry
    except ImportError:  # matplotlib < 3.9
        from matplotlib import rcsetup

        batch = [b.lower() for b in getattr(rcsetup, "non_interactive_bk", [])]
    else:
        batch = backend_registry.list_builtin(BackendFilter.NON_INTERACTIVE)
    return backend not in batch


class HumanWindow:
    """The window of ``render_mode="human"``: each :meth:`show` puts a frame on screen and
    waits 1 / fps seconds, as Gymnasium's human mode does.

    Without an interactive backend (no display) the frame is drawn to the Agg canvas of a
    pyplot figure and not shown; the first such window of the process says so (a warning on
    the ``crestrl.envs`` logger, which Python prints to stderr when logging is not set up).
    """

    warned = False  # once per process, not once per env

    def __init__(self, fps: float) -> None:
        self.fps = float(fps)
        self._fig: Any = None
        self._image: Any = None
        self._shown = True

    def show(self, frame: NDArray[np.uint8]) -> None:
        """Show ``frame`` in the window, opening it on first use."""
        import matplotlib.pyplot as plt

        if self._fig is None:
            self._shown = interactive_backend()
            if not self._shown and not HumanWindow.warned:
                HumanWindow.warned = True
                import matplotlib

                _log.warning(
                    "render_mode='human': matplotlib's backend is %r (no display), so frames "
                    "are drawn to the Agg canvas and not shown; use render_mode='rgb_array' to "
                    "get them as arrays",
                    matplotlib.get_backend(),
                )
            h, w = frame.shape[:2]
            self._fig = plt.figure("crestrl", figsize=(w / 100, h / 100), dpi=100)
            ax = self._fig.add_axes((0.0, 0.0, 1.0, 1.0))
            ax.set_axis_off()
            self._image = ax.imshow(frame)
        else:
            self._image.set_data(frame)
        if self._shown:
            plt.pause(1.0 / self.fps)
        else:
            self._fig.canvas.draw()

    def close(self) -> None:
        """Close the window, if open."""
        if self._fig is not None:
            import matplotlib.pyplot as plt

            plt.close(self._fig)
            self._fig = None
            self._image = None


def _rgba(color: str, alpha: float) -> tuple[float, float, float, float]:
    from matplotlib.colors import to_rgba

    r, g, bl, _ = to_rgba(color)
    return (r, g, bl, float(alpha))


class EnvView:
    """What an env's ``render()`` draws of its world (world 0): the frame as an RGB array, or,
    in ``"human"`` mode, the frame in a :class:`HumanWindow`. matplotlib loads with the first
    frame, so an env that never renders never imports it."""

    def __init__(self, fps: float) -> None:
        self.fps = fps
        self._renderer = LazyRenderer()
        self.window: HumanWindow | None = None

    def frame(self, world: World, *, cells: bool) -> NDArray[np.uint8]:
        """The current frame of the env's world, (H, W, 3) uint8."""
        return self._renderer.draw(world, 0, cells=cells)

    def show(self, world: World, *, cells: bool) -> None:
        """Draw the current frame into the human-mode window."""
        if self.window is None:
            self.window = HumanWindow(self.fps)
        self.window.show(self.frame(world, cells=cells))

    def render(self, world: World, mode: str, *, cells: bool) -> NDArray[np.uint8] | None:
        """The frame in ``"rgb_array"`` mode; in ``"human"`` mode show it and return None."""
        if mode == "human":
            self.show(world, cells=cells)
            return None
        return self.frame(world, cells=cells)

    def close(self) -> None:
        """Close the window and the renderer."""
        self._renderer.close()
        if self.window is not None:
            self.window.close()
            self.window = None
