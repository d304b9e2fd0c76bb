"""``crestrl bench`` section ``video``: frames per second of the NumPy video renderer
(:mod:`crestrl.drawing.video`) on a synthetic 3.3-sized episode, drawing alone (C3a and Sdf1
heat maps) and drawing with MP4 and GIF encoding, against the matplotlib renderer of the
environments (:mod:`crestrl.drawing.render`); needs the ``video`` extra, and is recorded as
skipped without it."""

from __future__ import annotations

import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from crestrl.bench import timing
from crestrl.bench.settings import BenchSettings, Progress, Section

__all__ = [
    "SECTION",
    "SUMMARY_KEYS",
    "VIDEO_GIF_STRIDE",
    "VIDEO_MPL_STRIDE",
    "VIDEO_PIXELS",
    "run",
]

#: Width and height of the frames drawn.
VIDEO_PIXELS = 480
# GIF and matplotlib rows draw every this many frames of the episode (they are slower).
#: The GIF rows draw every this many frames.
VIDEO_GIF_STRIDE = 5
#: The matplotlib rows draw every this many frames.
VIDEO_MPL_STRIDE = 10

#: The summary keys of bench.json this section fills.
SUMMARY_KEYS = (
    "video_frames_per_second",
    "video_mp4_frames_per_second",
    "video_speedup_vs_matplotlib",
)


def _video_missing() -> str | None:
    """Why the video section cannot run (the ``video`` extra is missing), or None."""
    try:
        import imageio_ffmpeg
        import PIL  # noqa: F401

        imageio_ffmpeg.get_ffmpeg_exe()
    except (ImportError, RuntimeError) as exc:
        return f"the video extra is not installed ({exc}); pip install 'crestrl[video]'"
    return None


def _video_trajectory(n_frames: int) -> Any:
    """A synthetic 3.3-sized episode (20 NC cells drifting up, 20 placodes, C3a every 5th frame
    on 51 x 51 nodes), so that no simulation is timed."""
    from crestrl.config import load_config
    from crestrl.io.trajectory import Trajectory
    from crestrl.kinds import ARRIVED, FOLLOWER, LEADER, MOVING, PLACODE
    from crestrl.world import sdf1_field

    cfg = load_config("leaders_followers")
    rng = np.random.default_rng(0)
    nc, placodes = 20, np.asarray(cfg.placode_positions())
    start = np.column_stack([rng.uniform(2.5, 7.5, nc), rng.uniform(0.5, 3.5, nc)])
    steps = rng.normal(0.0, 0.01, (n_frames, nc, 2))
    steps[..., 1] += 0.004  # a random walk drifting up
    cells = np.clip(start + np.cumsum(steps, axis=0), 0.25, 9.75)
    pos = np.concatenate([cells, np.broadcast_to(placodes, (n_frames, *placodes.shape))], 1)
    states = np.full(pos.shape[:2], MOVING)
    states[:, nc:] = ARRIVED
    states[n_frames // 2 :, :5] = ARRIVED
    kinds = [LEADER] * 5 + [FOLLOWER] * 15 + [PLACODE] * len(placodes)
    c3a_frames = np.arange(0, n_frames, 5)
    # A smooth stand-in for C3a (video encoders compress noise badly): a bump on every cell.
    nodes = np.arange(51) * 0.2
    gx, gy = np.meshgrid(nodes, nodes)
    c3a = np.empty((len(c3a_frames), 51, 51), dtype=np.float32)
    for k, t in enumerate(c3a_frames):
        d2 = (gx[..., None] - cells[t, :, 0]) ** 2 + (gy[..., None] - cells[t, :, 1]) ** 2
        c3a[k] = np.exp(-d2 / 2.0).sum(axis=2)
    return Trajectory(
        positions=pos,
        velocities=np.zeros_like(pos),
        states=states,
        kinds=np.array(kinds),
        diameters=np.full(len(kinds), 0.5),
        steps=np.arange(n_frames),
        dt=0.1,
        box=10.0,
        c3a=c3a,
        c3a_frames=c3a_frames,
        sdf1=sdf1_field(cfg)[::2, ::2].astype(np.float32),
        field_spacing=0.2,
    )


def run(s: BenchSettings, progress: Progress) -> dict[str, Any]:
    """Frames per second of the NumPy renderer (alone, MP4, GIF) and of the matplotlib one."""
    missing = _video_missing()
    if missing:
        return timing.skipped(missing)
    from crestrl.config import load_config
    from crestrl.drawing.render import Renderer
    from crestrl.drawing.video import FrameRenderer, render_video
    from crestrl.world import World

    traj = _video_trajectory(s.video_frames)
    n = traj.n_frames
    renderers = {f: FrameRenderer(traj, field=f, pixels=VIDEO_PIXELS) for f in ("c3a", "sdf1")}
    world = World(load_config("leaders_followers"))
    world.reset(positions=traj.positions[0, :20])
    mpl = Renderer(pixels=VIDEO_PIXELS)
    mpl_frames = range(0, n, VIDEO_MPL_STRIDE)

    def frames(field: str) -> float:
        t0 = time.perf_counter()
        for t in range(n):
            renderers[field].frame(t)
        return n / (time.perf_counter() - t0)

    def encoded(suffix: str, tmp: Path) -> float:
        stride = VIDEO_GIF_STRIDE if suffix == "gif" else 1
        info = render_video(
            traj, tmp / f"b.{suffix}", pixels=VIDEO_PIXELS, stride=stride, progress=False
        )
        return info.frames / info.seconds

    def matplotlib() -> float:
        t0 = time.perf_counter()
        for t in mpl_frames:
            world.positions[0, :20] = traj.positions[t, :20]
            mpl.draw(world)
        return len(mpl_frames) / (time.perf_counter() - t0)

    names = ("frame c3a", "frame sdf1", "mp4", "gif", "matplotlib")
    fps: dict[str, list[float]] = {k: [] for k in names}
    with tempfile.TemporaryDirectory() as tmp:
        frames("c3a")  # warm-up
        matplotlib()
        for k in range(s.video_repeats):
            progress(f"video: round {k + 1}/{s.video_repeats}")
            # Alternating, within one round: every row once.
            fps["frame c3a"].append(frames("c3a"))
            fps["frame sdf1"].append(frames("sdf1"))
            fps["mp4"].append(encoded("mp4", Path(tmp)))
            fps["gif"].append(encoded("gif", Path(tmp)))
            fps["matplotlib"].append(matplotlib())
    labels = {
        "frame c3a": "NumPy frames, C3a heat map, drawing only",
        "frame sdf1": "NumPy frames, Sdf1 heat map, drawing only",
        "mp4": "MP4 (H.264): drawing and encoding",
        "gif": f"GIF (every {VIDEO_GIF_STRIDE}th frame): drawing and encoding",
        "matplotlib": f"matplotlib env renderer (every {VIDEO_MPL_STRIDE}th frame)",
    }
    rows = [timing.row(labels[k], "frames/s", fps[k]) for k in names]
    ratios = [
        timing.ratio("NumPy frames / matplotlib renderer", fps["frame c3a"], fps["matplotlib"])
    ]
    return timing.measured(
        f"a synthetic {n}-frame episode of 20 NC cells and 20 placodes at {VIDEO_PIXELS} px, "
        "C3a stored every 5th frame on 51 x 51 nodes",
        rows,
        ratios,
        video_frames_per_second=rows[0]["median"],
        video_mp4_frames_per_second=rows[2]["median"],
        video_speedup_vs_matplotlib=ratios[0]["median"],
    )


#: The section as ``crestrl bench`` runs it.
SECTION = Section("video", "Video rendering", SUMMARY_KEYS, run)
