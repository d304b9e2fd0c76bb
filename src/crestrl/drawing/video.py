"""Videos of trajectories: MP4 (H.264, yuv420p: plays in browsers and players) and GIF.

Frames are drawn straight into RGB arrays with NumPy (a heat map of the chemical field, cells as
anti-aliased disks); only the status text goes through Pillow. ``crestrl bench --only video``
times it against the matplotlib renderer of the environments (docs/performance.md).

What a frame shows:

- the field as a heat map (viridis): C3a when the trajectory stores C3a frames (the latest
  stored frame at or before the shown one; scaled linearly from the frame's minimum to its
  maximum, see ``FrameRenderer._heat``), else Sdf1 (stored in the trajectory, or
  recomputed from a config; square-root stretch from 0 to its maximum, as in
  :mod:`crestrl.drawing.render`), or nothing; the field's name is written below the box;
- leaders red, followers blue, placodes green, each with a dark outline; an arrived cell that
  stays in the box (rules 'stay', 'chain') is drawn pale with a white outline; removed cells
  (rule 'remove') are not drawn;
- "step S" and "arrived k/N" (NC cells no longer moving, removed included) in a bar below the
  box, and an optional title above it.

Several trajectories (e.g. the same start without and with CoA, paper Videos S1/S2) can be put
side by side in one video with :func:`render_many`; they run frame by frame together, and a
trajectory that ended early holds its last frame.
"""

from __future__ import annotations

import math
import os
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal

import numpy as np
import numpy.typing as npt
from tqdm import tqdm

from crestrl.errors import CrestrlError
from crestrl.io.atomic import atomic_path
from crestrl.io.trajectory import Trajectory
from crestrl.kinds import ARRIVED, FOLLOWER, LEADER, MOVING, PLACODE, REMOVED, kind_rgb

if TYPE_CHECKING:
    from crestrl.config import Config

__all__ = [
    "FieldChoice",
    "FrameRenderer",
    "VideoInfo",
    "render_frame",
    "render_many",
    "render_video",
    "video_format",
]

#: Which field a frame shows: ``"auto"`` picks C3a when stored, else Sdf1 when available.
FieldChoice = Literal["auto", "c3a", "sdf1", "none"]

RGB = npt.NDArray[np.uint8]
StrPath = str | os.PathLike[str]

_FILL = {k: kind_rgb(k) for k in (LEADER, FOLLOWER, PLACODE)}
_EDGE = (20, 20, 20)
_ARRIVED_EDGE = (255, 255, 255)
_BACKGROUND = (30, 30, 30)  # title and status bars, gaps between panels
_NO_FIELD = (235, 235, 235)  # the box when no field is shown
_GAP = 4  # pixels between panels
_MACRO_BLOCK = 16  # H.264 encoders work on 16-pixel blocks; padding avoids a rescale
#: Largest side of a panel's box in pixels (limits before work: a frame is pixels^2 x 3 bytes).
MAX_PIXELS = 4096
#: Bytes of work arrays per pixel of a panel (float64 heat map and bilinear weights, disks).
_PANEL_PIXEL_BYTES = 64


def video_format(path: StrPath) -> Literal["mp4", "gif"]:
    """``"mp4"`` or ``"gif"`` from the suffix of ``path``; :class:`CrestrlError` otherwise."""
    suffix = Path(path).suffix.lower()
    if suffix == ".mp4":
        return "mp4"
    if suffix == ".gif":
        return "gif"
    raise CrestrlError(f"{path}: the video file must end in .mp4 or .gif, not {suffix!r}")


def _font(size: int) -> Any:
    from matplotlib import font_manager
    from PIL import ImageFont

    # matplotlib ships DejaVu Sans, so the text looks the same on every machine.
    return ImageFont.truetype(font_manager.findfont("DejaVu Sans"), size)


def _viridis_lut() -> RGB:
    from matplotlib import colormaps

    lut = colormaps["viridis"](np.linspace(0.0, 1.0, 256))[:, :3]
    return np.asarray(np.round(lut * 255), dtype=np.uint8)


def _bilinear_axis(coords: npt.NDArray[np.floating[Any]], n: int) -> tuple[Any, Any, Any]:
    """Lower node, upper node and weight of each coordinate (in node units) on ``n`` nodes."""
    c = np.clip(coords, 0.0, n - 1.0)
    lo = np.minimum(np.floor(c).astype(np.int64), max(n - 2, 0))
    hi = np.minimum(lo + 1, n - 1)
    return lo, hi, c - lo


@dataclass(frozen=True)
class VideoInfo:
    """What was written: the file, its frame count and size, and the time it took."""

    path: Path
    frames: int
    width: int
    height: int
    seconds: float

    @property
    def frames_per_second(self) -> float:
        """Rendering and encoding speed (not the playback rate)."""
        return self.frames / self.seconds if self.seconds > 0 else math.inf


class FrameRenderer:
    """Draws the frames of one trajectory as ``(H, W, 3)`` uint8 arrays.

    Args:
        traj: the trajectory.
        field: which field to show (see :data:`FieldChoice`). ``"c3a"`` needs C3a frames in
            the trajectory, ``"sdf1"`` a stored Sdf1 or ``config``.
        config: the run's config, used only to recompute Sdf1 when the trajectory has none.
        pixels: side of the square box in pixels.
        title: text in a bar above the box (``None``: no bar).
    """

    def __init__(
        self,
        traj: Trajectory,
        *,
        field: FieldChoice = "auto",
        config: Config | None = None,
        pixels: int = 480,
        title: str | None = None,
    ) -> None:
        if not 32 <= pixels <= MAX_PIXELS:
            raise ValueError(f"pixels must be in 32..{MAX_PIXELS}, got {pixels}")
        self.traj = traj
        self.pixels = pixels
        self.title = title
        self.kind, field_data, spacing = _choose_field(traj, field, config)
        self._bar = round(0.075 * pixels) if title is not None else 0
        # The status line sits in a bar below the box, not over it: followers gather at the
        # bottom wall (docs/model/measured.md 2.16) and text there would hide them.
        self._status_height = max(14, round(0.055 * pixels))
        self.height = self._bar + pixels + self._status_height
        self.width = pixels
        self._font = _font(max(10, round(0.034 * pixels)))
        self._scale = pixels / traj.box
        self._nc = traj.kinds != PLACODE
        self._n_cells = int(self._nc.sum())
        self._static: RGB | None = None
        self._cache: tuple[int, RGB] | None = None
        self._title_bar = self._draw_title_bar()
        self._status_bar = self._draw_status_bar()
        if self.kind != "none":
            assert field_data is not None and spacing is not None
            self._lut = _viridis_lut()
            # Pixel centres in node units; image row 0 is the top of the box (y = box).
            centres = (np.arange(pixels) + 0.5) / self._scale / spacing
            shape = field_data.shape[-2:]
            self._ix = _bilinear_axis(centres, shape[1])
            self._iy = _bilinear_axis(traj.box / spacing - centres, shape[0])
            if self.kind == "sdf1":
                self._static = self._heat(np.asarray(field_data), per_frame=False)
        else:
            self._static = np.full((pixels, pixels, 3), _NO_FIELD, dtype=np.uint8)
        self._setup_disks()

    # ------------------------------------------------------------------ pieces

    def _draw_title_bar(self) -> RGB:
        from PIL import Image, ImageDraw

        bar = Image.new("RGB", (self.width, self._bar), _BACKGROUND)
        if self.title:
            font = _font(max(10, round(0.042 * self.pixels)))
            ImageDraw.Draw(bar).text(
                (self.width // 2, self._bar // 2), self.title, fill=(240, 240, 240), font=font,
                anchor="mm",
            )  # fmt: skip
        return np.asarray(bar)

    def _draw_status_bar(self) -> RGB:
        """The status bar without the per-frame text: the field's name on the right."""
        from PIL import Image, ImageDraw

        bar = Image.new("RGB", (self.width, self._status_height), _BACKGROUND)
        label = {"c3a": "C3a (scaled per frame)", "sdf1": "Sdf1", "none": ""}[self.kind]
        pad = round(0.015 * self.pixels)
        ImageDraw.Draw(bar).text(
            (self.width - pad, self._status_height // 2), label, fill=(200, 200, 200),
            font=self._font, anchor="rm",
        )  # fmt: skip
        return np.asarray(bar)

    def _heat(self, field: npt.NDArray[np.floating[Any]], *, per_frame: bool) -> RGB:
        """The field resampled bilinearly onto the pixels and coloured, ``(P, P, 3)``.

        Sdf1 (``per_frame`` false) is stretched by a square root from 0 to its maximum, so its
        faint far field stays visible. C3a is scaled linearly from the frame's minimum to its
        maximum: with zero-flux walls and sources held at C = 1 it fills the box toward a
        uniform 1, and a fixed scale would turn the whole box one colour while the gradients
        that the cells follow are still there.
        """
        y0, y1, wy = self._iy
        x0, x1, wx = self._ix
        f = np.asarray(field, dtype=np.float32)
        rows = f[y0] * (1 - wy)[:, None] + f[y1] * wy[:, None]  # (P, nx)
        img = rows[:, x0] * (1 - wx) + rows[:, x1] * wx  # (P, P)
        lo = float(f.min()) if per_frame else 0.0
        span = float(f.max()) - lo
        level = np.clip((img - lo) / span, 0.0, 1.0) if span > 0 else np.zeros_like(img)
        if not per_frame:
            level = np.sqrt(level)
        return np.asarray(self._lut[(level * 255.0 + 0.5).astype(np.uint8)])

    def _background(self, t: int) -> RGB:
        if self._static is not None:
            return self._static
        assert self.traj.c3a_frames is not None and self.traj.c3a is not None
        k = max(0, int(np.searchsorted(self.traj.c3a_frames, t, side="right")) - 1)
        if self._cache is None or self._cache[0] != k:
            self._cache = (k, self._heat(self.traj.c3a[k], per_frame=True))
        return self._cache[1]

    def _setup_disks(self) -> None:
        """Radii and the fixed patch size of the disk stamps (see :meth:`_particles`)."""
        traj = self.traj
        s = self._scale
        self._radius = (traj.diameters / 2 * s).astype(np.float32)  # (N,)
        self._edge = np.float32(max(1.0, 0.08 * s * float(np.min(traj.diameters))))
        # Every stamp is a k x k patch; the canvas has a margin of k so patches never leave it.
        self._k = int(np.ceil(2 * float(self._radius.max()))) + 4
        fill = np.array([_FILL[int(k)] for k in traj.kinds], dtype=np.float32)  # (N, 3)
        pale = (fill + 255.0) // 2  # halfway to white
        self._fills = (fill, pale)

    def _particles(self, canvas: RGB, t: int) -> None:
        """Blend every visible particle into ``canvas`` (the box with a margin of ``k``).

        Coverage is linear across the one-pixel rim of each disk: cheap and smooth
        anti-aliasing. All stamps are computed at once; only the blending loops, in particle
        order, so overlapping rims compose the same way every frame.
        """
        traj, k, s = self.traj, self._k, self._scale
        states = traj.states[t]
        placode = ~self._nc
        shown = np.flatnonzero(placode | (states != REMOVED))
        if shown.size == 0:
            return
        arrived = self._nc[shown] & (states[shown] == ARRIVED)
        x = traj.positions[t, shown, 0] * s + k
        y = (traj.box - traj.positions[t, shown, 1]) * s + k
        i0 = np.floor(y).astype(np.int64) - k // 2
        j0 = np.floor(x).astype(np.int64) - k // 2
        ar = np.arange(k, dtype=np.float32) + 0.5
        yy = (i0[:, None] + ar[None, :] - y[:, None]).astype(np.float32)[:, :, None]
        xx = (j0[:, None] + ar[None, :] - x[:, None]).astype(np.float32)[:, None, :]
        dist = np.sqrt(xx * xx + yy * yy)  # (n, k, k)
        r = self._radius[shown][:, None, None]
        outer = np.clip(r + 0.5 - dist, 0.0, 1.0)
        inner = np.clip(r - self._edge + 0.5 - dist, 0.0, 1.0)
        fill = np.where(arrived[:, None], self._fills[1][shown], self._fills[0][shown])
        edge = np.where(
            arrived[:, None],
            np.asarray(_ARRIVED_EDGE, dtype=np.float32),
            np.asarray(_EDGE, dtype=np.float32),
        )
        # Premultiplied colour of each stamp (outline on the rim, fill inside), + 0.5 so that
        # the conversion back to uint8, which truncates, rounds.
        colour = (outer - inner)[..., None] * edge[:, None, None, :]
        colour += inner[..., None] * fill[:, None, None, :] + 0.5
        keep = (1.0 - outer)[..., None]
        for n in range(shown.size):
            window = canvas[i0[n] : i0[n] + k, j0[n] : j0[n] + k]
            window[...] = window * keep[n] + colour[n]

    def _status(self, t: int) -> RGB:
        from PIL import Image, ImageDraw

        traj = self.traj
        arrived = int((traj.states[t, self._nc] != MOVING).sum())
        im = Image.fromarray(self._status_bar)
        pad = round(0.015 * self.pixels)
        ImageDraw.Draw(im).text(
            (pad, self._status_height // 2),
            f"step {int(traj.steps[t])}   arrived {arrived}/{self._n_cells}",
            fill=(255, 255, 255), font=self._font, anchor="lm",
        )  # fmt: skip
        return np.asarray(im)

    # ------------------------------------------------------------------ public

    def frame(self, t: int) -> RGB:
        """Frame ``t`` of the trajectory (negative counts from the end), ``(H, W, 3)`` uint8."""
        n = self.traj.n_frames
        if not -n <= t < n:
            raise IndexError(f"frame {t} out of range for {n} frames")
        t %= n
        k, p, top = self._k, self.pixels, self._bar
        canvas = np.empty((p + 2 * k, p + 2 * k, 3), dtype=np.uint8)
        canvas[k : k + p, k : k + p] = self._background(t)
        self._particles(canvas, t)
        out = np.empty((self.height, self.width, 3), dtype=np.uint8)
        out[:top] = self._title_bar
        out[top : top + p] = canvas[k : k + p, k : k + p]
        out[top + p :] = self._status(t)
        return out


def _choose_field(
    traj: Trajectory, field: str, config: Config | None
) -> tuple[str, npt.NDArray[np.floating[Any]] | None, float | None]:
    """``(kind, data, spacing)``: ``data`` is ``(K, ny, nx)`` for C3a, ``(ny, nx)`` for Sdf1."""
    if field not in ("auto", "c3a", "sdf1", "none"):
        raise CrestrlError(f"field must be auto, c3a, sdf1 or none, got {field!r}")
    if config is not None and not math.isclose(config.box.size, traj.box):
        raise CrestrlError(
            f"the config's box ({config.box.size}) differs from the trajectory's ({traj.box})"
        )
    if field == "none":
        return "none", None, None
    if field in ("auto", "c3a") and traj.c3a is not None:
        return "c3a", traj.c3a, traj.field_spacing
    if field == "c3a":
        raise CrestrlError(
            "the trajectory holds no C3a frames; record them with `crestrl simulate "
            "--c3a-every K` (simulate(..., c3a_every=K)), or choose another field"
        )
    if traj.sdf1 is not None:
        return "sdf1", traj.sdf1, traj.field_spacing
    if config is not None:
        from crestrl.world import sdf1_field

        return "sdf1", sdf1_field(config), config.grid.spacing
    if field == "sdf1":
        raise CrestrlError(
            "the trajectory stores no Sdf1 field and no config was given to recompute it"
        )
    return "none", None, None


def render_frame(
    traj: Trajectory,
    frame: int = -1,
    *,
    field: FieldChoice = "auto",
    config: Config | None = None,
    pixels: int = 480,
    title: str | None = None,
) -> RGB:
    """One frame as an ``(H, W, 3)`` uint8 image (e.g. a snapshot for a figure); see
    :class:`FrameRenderer` for the arguments. Default: the last frame."""
    return FrameRenderer(traj, field=field, config=config, pixels=pixels, title=title).frame(frame)


def _frame_indices(n_frames: int, stride: int) -> list[int]:
    """``0, stride, 2 stride, ...`` and always the last frame, so the video shows the end."""
    idx = list(range(0, n_frames, stride))
    if idx[-1] != n_frames - 1:
        idx.append(n_frames - 1)
    return idx


def _canvas_size(n: int, columns: int, shape: tuple[int, int]) -> tuple[int, int]:
    """``(height, width)`` of ``n`` panels of ``shape`` in a grid, padded to macro blocks."""
    h, w = shape
    rows = math.ceil(n / columns)
    height = rows * h + (rows - 1) * _GAP
    width = columns * w + (columns - 1) * _GAP
    return height + -height % _MACRO_BLOCK, width + -width % _MACRO_BLOCK


def _compose(panels: list[RGB], columns: int, shape: tuple[int, int]) -> RGB:
    """Panels of one size in a grid with gaps, padded to whole macro blocks."""
    h, w = shape
    out = np.empty((*_canvas_size(len(panels), columns, shape), 3), dtype=np.uint8)
    out[:] = _BACKGROUND
    for k, panel in enumerate(panels):
        r, c = divmod(k, columns)
        y, x = r * (h + _GAP), c * (w + _GAP)
        out[y : y + h, x : x + w] = panel
    return out


def render_many(
    trajs: Sequence[Trajectory],
    out: StrPath,
    *,
    titles: Sequence[str | None] | None = None,
    columns: int | None = None,
    fps: float = 30.0,
    stride: int = 1,
    pixels: int = 480,
    field: FieldChoice = "auto",
    configs: Sequence[Config | None] | None = None,
    progress: bool = True,
) -> VideoInfo:
    """Write several trajectories side by side as one video (``.mp4`` or ``.gif``).

    The video shows frames ``s = 0, stride, 2 stride, ...`` and the last frame of the longest
    trajectory; trajectory ``k`` shows its frame ``min(s, T_k - 1)``, so trajectories of one
    scenario run in step and one that ended early holds its last frame. The file is written
    atomically: to a hidden temporary name beside ``out``, renamed when complete; an existing
    ``out`` is replaced.

    Args:
        trajs: one or more trajectories.
        out: ``.mp4`` (H.264, yuv420p) or ``.gif`` (looping; every frame is kept in memory
            as 1 byte a pixel, so use a stride for long runs).
        titles: one title per trajectory (``None`` entries: no title), or ``None``.
        columns: panels per row (default: all in one row).
        fps: playback frames per second (GIF stores hundredths of a second per frame, so
            30 plays at about 33).
        stride: draw every ``stride``-th frame.
        pixels: side of each panel's box in pixels.
        field: which field each panel shows (see :data:`FieldChoice`).
        configs: the run config of each trajectory, to recompute Sdf1 when not stored.
        progress: show a tqdm progress bar.
    """
    fmt = video_format(out)
    if fmt == "mp4":
        _require_ffmpeg()
    if not trajs:
        raise ValueError("render_many needs at least one trajectory")
    if stride < 1 or not (math.isfinite(fps) and fps > 0):
        raise ValueError(f"need stride >= 1 and fps > 0, got stride={stride}, fps={fps}")
    n = len(trajs)
    titles = list(titles) if titles is not None else [None] * n
    cfgs = list(configs) if configs is not None else [None] * n
    if len(titles) != n or len(cfgs) != n:
        raise ValueError(f"need one title and one config per trajectory ({n})")
    # One title bar for all panels or none, so that the panels line up.
    if any(t is not None for t in titles):
        titles = [t if t is not None else "" for t in titles]
    if not 32 <= pixels <= MAX_PIXELS:
        raise ValueError(f"pixels must be in 32..{MAX_PIXELS}, got {pixels}")
    from crestrl.config import check_bytes

    check_bytes(
        f"rendering {n} panel(s) of {pixels} pixels", _render_memory(trajs, fmt, stride, pixels)
    )
    renderers = [
        FrameRenderer(tr, field=field, config=c, pixels=pixels, title=ti)
        for tr, c, ti in zip(trajs, cfgs, titles, strict=True)
    ]
    cols = n if columns is None else max(1, min(columns, n))
    shape = (renderers[0].height, renderers[0].width)
    longest = max(tr.n_frames for tr in trajs)
    indices = _frame_indices(longest, stride)

    def frames() -> Any:
        for i in indices:
            yield _compose([r.frame(min(i, r.traj.n_frames - 1)) for r in renderers], cols, shape)

    start = time.perf_counter()
    path = Path(out)
    bar = tqdm(total=len(indices), desc=path.name, unit="frame", disable=not progress)
    height, width = _canvas_size(n, cols, shape)
    with bar, atomic_path(path) as tmp:
        if fmt == "mp4":
            _write_mp4(tmp, frames(), (width, height), fps, bar)
        else:
            _write_gif(tmp, frames(), fps, bar)
    return VideoInfo(path, len(indices), width, height, time.perf_counter() - start)


def _render_memory(
    trajs: Sequence[Trajectory], fmt: str, stride: int, pixels: int
) -> dict[str, int]:
    """Bytes a video will take, by part, before any frame is drawn: the work arrays of each
    panel and, for a GIF, every frame of the canvas (kept until the file is written)."""
    panel = pixels * (pixels + round(0.075 * pixels) + max(14, round(0.055 * pixels)))
    frames = len(_frame_indices(max(tr.n_frames for tr in trajs), stride))
    canvas = len(trajs) * (panel + _GAP * (pixels + _GAP))
    return {
        "panels": len(trajs) * panel * _PANEL_PIXEL_BYTES,
        # A GIF keeps every frame at 1 byte a pixel; an MP4 streams them, an RGB frame or two.
        "frames": frames * canvas if fmt == "gif" else 2 * canvas * 3,
    }


def render_video(
    traj: Trajectory,
    out: StrPath,
    *,
    fps: float = 30.0,
    stride: int = 1,
    pixels: int = 480,
    field: FieldChoice = "auto",
    config: Config | None = None,
    title: str | None = None,
    progress: bool = True,
) -> VideoInfo:
    """Write one trajectory as a video (``.mp4`` or ``.gif``); see :func:`render_many`."""
    return render_many(
        [traj],
        out,
        titles=[title],
        fps=fps,
        stride=stride,
        pixels=pixels,
        field=field,
        configs=[config],
        progress=progress,
    )


def _require_ffmpeg() -> None:
    try:
        import imageio_ffmpeg

        imageio_ffmpeg.get_ffmpeg_exe()
    except (ImportError, RuntimeError) as exc:
        raise CrestrlError(
            f"MP4 output needs imageio-ffmpeg ({exc}); install crestrl[video] or write a .gif"
        ) from None


def _write_mp4(path: Path, frames: Any, size: tuple[int, int], fps: float, bar: Any) -> None:
    import imageio_ffmpeg

    writer = imageio_ffmpeg.write_frames(
        str(path),
        size,
        fps=fps,
        codec="libx264",
        pix_fmt_in="rgb24",
        pix_fmt_out="yuv420p",  # what every player and browser decodes
        quality=None,
        macro_block_size=_MACRO_BLOCK,
        ffmpeg_log_level="error",
        # The temporary name ends in .tmp, so the container is named explicitly; faststart
        # puts the index first so that a browser can start playing before the end arrives.
        # crf 20 keeps the thin outlines sharp; preset "veryfast" is the fastest at no larger
        # files (docs/model/measured.md 2.16).
        output_params=[
            *("-crf", "20", "-preset", "veryfast"),
            *("-f", "mp4", "-movflags", "+faststart"),
        ],
    )
    writer.send(None)
    try:
        for frame in frames:
            writer.send(np.ascontiguousarray(frame))
            bar.update(1)
    finally:
        writer.close()


def _write_gif(path: Path, frames: Any, fps: float, bar: Any) -> None:
    from PIL import Image

    images = []
    for frame in frames:
        # An adaptive palette per frame (the heat map needs more than a fixed one); fast octree
        # is much faster than median cut and looks the same (docs/model/measured.md 2.16).
        images.append(Image.fromarray(frame).quantize(colors=255, method=Image.Quantize.FASTOCTREE))
        bar.update(1)
    with open(path, "wb") as fh:
        images[0].save(
            fh,
            format="GIF",
            save_all=True,
            append_images=images[1:],
            duration=max(1, round(1000.0 / fps)),
            loop=0,
        )
