"""`crestrl render` end to end on trajectories written by `crestrl simulate`, and its errors."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from crestrl.cli import main
from crestrl.io.trajectory import load_npz

imageio = pytest.importorskip("imageio.v2")
pytest.importorskip("imageio_ffmpeg")

TINY = ["--set", "leaders.count=3", "--set", "episode.max_steps=30", "--quiet"]


def _simulate(out: Path, scenario: str = "leaders_coa", *extra: str) -> Path:
    args = ["simulate", scenario, "--episodes", "2", "--save-trajectories", "2"]
    assert main([*args, "--seed", "1", "--out", str(out), *TINY, *extra]) == 0
    return out


@pytest.fixture(scope="module")
def runs(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    base = tmp_path_factory.mktemp("runs")
    return {
        "coa": _simulate(base / "coa", "leaders_coa", "--c3a-every", "5"),
        "cil": _simulate(base / "cil", "leaders_cil"),
    }


def _frames(path: Path) -> list[np.ndarray]:
    if path.suffix == ".gif":
        return list(imageio.mimread(path))
    with imageio.get_reader(path, format="FFMPEG") as reader:
        return [frame for frame in reader]  # list(reader) asks len(), which is inf


def test_simulate_stores_c3a_frames(runs: dict[str, Path]) -> None:
    traj = load_npz(runs["coa"] / "trajectories" / "episode_0000.npz")
    assert traj.c3a is not None and traj.c3a_frames is not None
    assert traj.c3a_frames[:3].tolist() == [0, 5, 10]
    assert load_npz(runs["cil"] / "trajectories" / "episode_0001.npz").c3a is None


def test_render_run_directory_mp4(runs: dict[str, Path], tmp_path: Path, capsys) -> None:
    out = tmp_path / "videos" / "coa.mp4"  # the folder is created
    assert main(["render", str(runs["coa"]), "--out", str(out), "--quiet", "--pixels", "96"]) == 0
    traj = load_npz(runs["coa"] / "trajectories" / "episode_0000.npz")
    frames = _frames(out)
    assert len(frames) == traj.n_frames
    assert frames[0].shape[1] == 96 and frames[0].shape[0] % 16 == 0
    assert "frames" in capsys.readouterr().out
    assert sorted(p.name for p in out.parent.iterdir()) == ["coa.mp4"]


def test_render_episode_file_stride_and_pair(runs: dict[str, Path], tmp_path: Path) -> None:
    gif = tmp_path / "ep1.gif"
    args = ["--quiet", "--pixels", "64"]
    assert main(["render", str(runs["coa"]), "--episode", "1", "--out", str(gif), *args]) == 0
    n = load_npz(runs["coa"] / "trajectories" / "episode_0001.npz").n_frames
    assert len(_frames(gif)) == n
    one = runs["cil"] / "trajectories" / "episode_0000.npz"
    mp4 = tmp_path / "one.mp4"
    assert main(["render", str(one), "--out", str(mp4), "--stride", "4", *args]) == 0
    t = load_npz(one).n_frames
    assert len(_frames(mp4)) == len(range(0, t, 4)) + ((t - 1) % 4 != 0)
    pair = tmp_path / "pair.mp4"
    code = main(["render", str(runs["cil"]), str(runs["coa"]), "--out", str(pair), *args])
    assert code == 0
    assert _frames(pair)[0].shape[1] == 144  # 64 + 4 + 64, padded to 16
    grid = tmp_path / "all.mp4"
    assert main(["render", str(runs["coa"]), "--episode", "all", "--out", str(grid), *args]) == 0
    # replacing needs --force
    assert main(["render", str(one), "--out", str(mp4), *args]) == 2
    assert main(["render", str(one), "--out", str(mp4), "--force", *args]) == 0


def _run(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "crestrl", *args], capture_output=True, text=True, timeout=300
    )


def test_errors_one_line_exit_2_nothing_written(
    runs: dict[str, Path], tmp_path: Path, capsys
) -> None:
    notes = tmp_path / "notes.npz"
    notes.write_text("not a zip archive")
    other = tmp_path / "other.npz"
    np.savez(other, positions=np.zeros((1, 1, 2)))
    empty = tmp_path / "empty_run"
    empty.mkdir()
    existing = tmp_path / "keep.mp4"
    existing.write_bytes(b"precious")
    folder = tmp_path / "folder.mp4"
    folder.mkdir()
    out = tmp_path / "out.mp4"
    cases = [
        ([str(tmp_path / "nowhere.npz"), "--out", str(out)], "does not exist"),
        ([str(notes), "--out", str(out)], "not a crestrl trajectory"),
        ([str(other), "--out", str(out)], "is not a crestrl trajectory file"),
        ([str(empty), "--out", str(out)], "holds no trajectories"),
        ([str(runs["coa"]), "--out", str(tmp_path / "out.avi")], ".mp4 or .gif"),
        ([str(runs["coa"]), "--out", str(existing)], "--force"),
        ([str(runs["coa"]), "--out", str(folder), "--force"], "is a directory"),
        ([str(runs["coa"]), "--episode", "7", "--out", str(out)], "saved episodes: 0, 1"),
        ([str(runs["cil"]), "--field", "c3a", "--out", str(out)], "episode_0000.npz holds no C3a"),
        ([str(notes), "--episode", "0", "--out", str(out)], "run directories"),
    ]
    before = sorted(p.name for p in tmp_path.iterdir())
    for args, fragment in cases:
        assert main(["render", *args, "--quiet"]) == 2, args
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and fragment in err, (args, err)
    assert sorted(p.name for p in tmp_path.iterdir()) == before
    assert existing.read_bytes() == b"precious"
    # through the real entry point: no traceback, argparse errors the same way
    for args, fragment in [
        (["render", str(notes), "--out", str(out)], "not a crestrl trajectory"),
        (["render", str(runs["coa"]), "--out", str(out), "--fps", "0"], "at least 1"),
        (["render", str(runs["coa"]), "--out", str(out), "--episode", "x"], "not an integer"),
    ]:
        proc = _run(*args)
        assert proc.returncode == 2
        assert proc.stderr.count("\n") == 1 and fragment in proc.stderr, proc.stderr
        assert "Traceback" not in proc.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == before


def test_simulate_c3a_every_errors(tmp_path: Path, capsys) -> None:
    base = ["simulate", "leaders_cil", "--episodes", "1", "--quiet"]
    code = main([*base, "--c3a-every", "5", "--out", str(tmp_path / "a")])
    assert code == 2 and "--save-trajectories" in capsys.readouterr().err
    code = main(
        [*base, "--c3a-every", "5", "--save-trajectories", "1", "--out", str(tmp_path / "a")]
    )
    assert code == 2 and "c3a.enabled" in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []
