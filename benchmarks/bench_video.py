"""Time video rendering: frames per second of the NumPy renderer, with and without encoding.

Rows, measured in one run on a synthetic 3.3-sized episode (20 NC cells, 20 placodes, C3a
stored every 5th frame on 51 x 51 nodes), so no simulation is needed:

* ``frame c3a`` / ``frame sdf1``: :class:`crestrl.drawing.video.FrameRenderer` alone;
* ``mp4`` / ``gif``: :func:`crestrl.drawing.video.render_video`, drawing and encoding;
* ``matplotlib``: the Agg renderer of the environments (``crestrl.drawing.render.Renderer``) on a
  world with the same particles, for comparison.

Usage::

    python benchmarks/bench_video.py --frames 1500 --pixels 480
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np

from crestrl.config import load_config
from crestrl.drawing.video import FrameRenderer, render_video
from crestrl.io.trajectory import Trajectory
from crestrl.kinds import ARRIVED, FOLLOWER, LEADER, MOVING, PLACODE
from crestrl.world import World, sdf1_field


def synthetic(n_frames: int) -> Trajectory:
    cfg = load_config("leaders_followers")
    rng = np.random.default_rng(0)
    nc, placodes = 20, np.asarray(cfg.placode_positions())
    start = np.column_stack([rng.uniform(2.5, 7.5, nc), rng.uniform(0.5, 3.5, nc)])
    # a random walk drifting up at 0.004 per frame
    steps = rng.normal(0.0, 0.01, (n_frames, nc, 2))
    steps[..., 1] += 0.004
    cells = np.clip(start + np.cumsum(steps, axis=0), 0.25, 9.75)
    pos = np.concatenate([cells, np.broadcast_to(placodes, (n_frames, *placodes.shape))], 1)
    states = np.full(pos.shape[:2], MOVING)
    states[:, nc:] = ARRIVED
    states[n_frames // 2 :, :5] = ARRIVED
    kinds = [LEADER] * 5 + [FOLLOWER] * 15 + [PLACODE] * len(placodes)
    c3a_frames = np.arange(0, n_frames, 5)
    # a smooth stand-in for C3a (video encoders compress noise badly): a bump on every cell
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


def rate(frames: int, seconds: float) -> str:
    return f"{frames / seconds:8.1f} frames/s  ({seconds:6.2f} s for {frames} frames)"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=1500)
    ap.add_argument("--pixels", type=int, default=480)
    ap.add_argument("--gif-frames", type=int, default=300)
    ap.add_argument("--mpl-frames", type=int, default=100)
    args = ap.parse_args()
    traj = synthetic(args.frames)
    for field in ("c3a", "sdf1"):
        r = FrameRenderer(traj, field=field, pixels=args.pixels)  # type: ignore[arg-type]
        t0 = time.perf_counter()
        for t in range(traj.n_frames):
            r.frame(t)
        print(f"frame {field:4s}   {rate(traj.n_frames, time.perf_counter() - t0)}")
    with tempfile.TemporaryDirectory() as tmp:
        info = render_video(traj, Path(tmp) / "b.mp4", pixels=args.pixels, progress=False)
        size = (Path(tmp) / "b.mp4").stat().st_size / 1e6
        print(f"mp4          {rate(info.frames, info.seconds)}  {size:.1f} MB")
        info = render_video(
            traj,
            Path(tmp) / "b.gif",
            pixels=args.pixels,
            stride=max(1, args.frames // args.gif_frames),
            progress=False,
        )
        size = (Path(tmp) / "b.gif").stat().st_size / 1e6
        print(f"gif          {rate(info.frames, info.seconds)}  {size:.1f} MB")

    from crestrl.drawing.render import Renderer

    world = World(load_config("leaders_followers"))
    world.reset(positions=traj.positions[0, :20])
    mpl = Renderer(pixels=args.pixels)
    t0 = time.perf_counter()
    for t in range(args.mpl_frames):
        world.positions[0, :20] = traj.positions[t, :20]
        mpl.draw(world)
    print(f"matplotlib   {rate(args.mpl_frames, time.perf_counter() - t0)}")


if __name__ == "__main__":
    main()
