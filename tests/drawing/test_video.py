"""Videos: MP4 and GIF read back with imageio, what a frame shows, field choice, atomic writes."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from crestrl.config import load_config
from crestrl.drawing.video import (
    FrameRenderer,
    render_frame,
    render_many,
    render_video,
    video_format,
)
from crestrl.errors import CrestrlError
from crestrl.io.trajectory import Trajectory
from crestrl.kinds import ARRIVED, FOLLOWER, LEADER, MOVING, PLACODE, REMOVED

imageio = pytest.importorskip("imageio.v2")
pytest.importorskip("imageio_ffmpeg")

LEADER_RGB, FOLLOWER_RGB, PLACODE_RGB = (214, 39, 40), (31, 119, 180), (44, 160, 44)
NO_FIELD = (235, 235, 235)


def _traj(n_frames: int = 10, *, c3a: bool = True, sdf1: bool = True) -> Trajectory:
    """A leader, a follower that arrives at frame 5, a cell removed at frame 3, a placode."""
    pos = np.empty((n_frames, 4, 2))
    pos[:, 0] = np.column_stack([np.linspace(2, 4, n_frames), np.full(n_frames, 2.0)])
    pos[:, 1] = [7.0, 3.0]
    pos[:, 2] = [2.0, 8.0]
    pos[:, 3] = [5.0, 5.0]
    states = np.full((n_frames, 4), MOVING)
    states[5:, 1] = ARRIVED
    states[3:, 2] = REMOVED
    states[:, 3] = ARRIVED
    y = np.linspace(0.0, 1.0, 11)
    field = np.broadcast_to(y[:, None], (11, 11))  # grows with y: bright at the top
    return Trajectory(
        positions=pos,
        velocities=np.zeros_like(pos),
        states=states,
        kinds=np.array([LEADER, FOLLOWER, LEADER, PLACODE]),
        diameters=np.full(4, 0.5),
        steps=np.arange(n_frames),
        dt=0.1,
        box=10.0,
        c3a=np.stack([field, field[::-1]]) if c3a else None,
        c3a_frames=np.array([0, 4]) if c3a else None,
        sdf1=field if sdf1 else None,
        field_spacing=1.0 if (c3a or sdf1) else None,
    )


def _pixel(img: np.ndarray, r: FrameRenderer, x: float, y: float) -> tuple[int, ...]:
    """The colour at box point (x, y) of a frame without a title bar."""
    s = r.pixels / r.traj.box
    return tuple(int(c) for c in img[int((r.traj.box - y) * s), int(x * s)])


def _read_mp4(path: Path) -> list[np.ndarray]:
    with imageio.get_reader(path, format="FFMPEG") as reader:
        # not list(reader): it asks len(), which is inf for this reader
        return [frame for frame in reader]


def test_mp4_and_gif_frame_count_and_size(tmp_path: Path) -> None:
    traj = _traj()
    info = render_video(traj, tmp_path / "a.mp4", pixels=96, fps=10, progress=False)
    frames = _read_mp4(tmp_path / "a.mp4")
    assert len(frames) == info.frames == 10
    r = FrameRenderer(traj, pixels=96)
    assert frames[0].shape == (info.height, info.width, 3)
    # padded to whole 16-pixel blocks for H.264, not rescaled
    assert info.width == 96 and info.height % 16 == 0 and 0 <= info.height - r.height < 16
    info = render_video(traj, tmp_path / "a.gif", pixels=96, stride=4, progress=False)
    gif = imageio.mimread(tmp_path / "a.gif")
    assert len(gif) == info.frames == 4  # frames 0, 4, 8 and the last
    assert np.asarray(gif[0]).shape[:2] == (info.height, info.width)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.gif", "a.mp4"]


def test_side_by_side_runs_to_the_longest(tmp_path: Path) -> None:
    short, long = _traj(6), _traj(12)
    info = render_many(
        [short, long], tmp_path / "pair.mp4", titles=["S1", "S2"], pixels=96, progress=False
    )
    frames = _read_mp4(tmp_path / "pair.mp4")
    assert len(frames) == info.frames == 12
    assert info.width == 208  # 96 + 4 + 96, padded to 16
    grid = render_many(
        [short, long, long], tmp_path / "grid.gif", columns=2, pixels=64, progress=False
    )
    assert grid.width == 144 and grid.frames == 12


def test_frame_shows_cells_by_kind_and_state() -> None:
    traj = _traj()
    r = FrameRenderer(traj, field="none", pixels=200)
    img = r.frame(6)
    assert img.shape == (r.height, 200, 3)
    assert _pixel(img, r, *traj.positions[6, 0]) == LEADER_RGB
    # arrived: the follower's colour halfway to white, with a white outline
    pale = tuple((c + 255) // 2 for c in FOLLOWER_RGB)
    assert _pixel(img, r, 7.0, 3.0) == pale
    assert min(_pixel(img, r, 7.0 + 0.24, 3.0)) >= 250
    assert _pixel(img, r, 2.0, 8.0) == NO_FIELD  # removed: not drawn
    assert _pixel(img, r, 5.0, 5.0) == PLACODE_RGB
    before = r.frame(2)
    assert _pixel(before, r, 7.0, 3.0) == FOLLOWER_RGB
    assert _pixel(before, r, 2.0, 8.0) == LEADER_RGB


def test_field_orientation_and_c3a_frames() -> None:
    from matplotlib import colormaps

    lut = np.round(colormaps["viridis"]([0.0, 1.0])[:, :3] * 255).astype(int)
    traj = _traj()
    r = FrameRenderer(traj, field="sdf1", pixels=100)
    img = r.frame(0)
    # Sdf1 = y / 10 grows with y: bright at the top of the image. The bottom pixel row is at
    # y = 0.05, value 0.005, shown through the square-root stretch.
    np.testing.assert_allclose(_pixel(img, r, 9.0, 9.99), lut[1], atol=2)
    sqrt_lut = np.round(np.asarray(colormaps["viridis"](round(np.sqrt(0.005) * 255)))[:3] * 255)
    np.testing.assert_allclose(_pixel(img, r, 9.0, 0.01), sqrt_lut, atol=2)
    c = FrameRenderer(traj, field="c3a", pixels=100)
    # stored C3a frames: 0 (grows with y) until frame 3, then 4 (flipped); linear scale
    np.testing.assert_allclose(_pixel(c.frame(3), c, 9.0, 9.99), lut[1], atol=2)
    np.testing.assert_allclose(_pixel(c.frame(3), c, 9.0, 0.01), lut[0], atol=2)
    np.testing.assert_allclose(_pixel(c.frame(4), c, 9.0, 9.99), lut[0], atol=2)
    assert FrameRenderer(traj).kind == "c3a"


def test_field_choice_and_errors() -> None:
    bare = _traj(c3a=False, sdf1=False)
    assert FrameRenderer(bare).kind == "none"
    with pytest.raises(CrestrlError, match="no C3a frames"):
        FrameRenderer(bare, field="c3a")
    with pytest.raises(CrestrlError, match="no Sdf1"):
        FrameRenderer(bare, field="sdf1")
    cfg = load_config("single_leader")
    r = FrameRenderer(bare, config=cfg, pixels=64)
    assert r.kind == "sdf1"  # recomputed from the config
    with pytest.raises(CrestrlError, match="box"):
        FrameRenderer(bare, config=load_config("single_leader", ["box.size=12"]))
    snap = render_frame(_traj(), title="a title", pixels=64)
    assert snap.shape[1] == 64 and snap.shape[0] > 64


def test_bad_suffix_and_failures_leave_nothing(tmp_path: Path) -> None:
    with pytest.raises(CrestrlError, match=r"\.mp4 or \.gif"):
        render_video(_traj(), tmp_path / "a.avi", progress=False)
    assert video_format("A.MP4") == "mp4"
    with pytest.raises(CrestrlError):
        render_video(_traj(c3a=False), tmp_path / "a.mp4", field="c3a", progress=False)
    assert list(tmp_path.iterdir()) == []
