"""`crestrl view` end to end: the page holds the trajectory exactly, finds the trajectories of
simulate and reproduce outputs, and refuses bad input in one line before writing anything.

What the page draws in a browser is checked by tests/browser/test_viewer_browser.py."""

from __future__ import annotations

import base64
import json
import re
from pathlib import Path

import numpy as np
import pytest

from crestrl.cli import main
from crestrl.config import load_config
from crestrl.drawing.viewer import MAX_PAGE_BYTES, frame_indices, viewer_html
from crestrl.io.trajectory import load_npz, save_npz
from crestrl.reproduce.videos import kept_trajectory

TINY = ["--set", "leaders.count=3", "--set", "followers.count=3", "--set", "episode.max_steps=60"]


@pytest.fixture(scope="module")
def sim(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A simulate run of leaders and followers with C3a frames (two saved episodes)."""
    out = tmp_path_factory.mktemp("runs") / "lf"
    args = ["simulate", "leaders_followers", "--episodes", "2", "--save-trajectories", "2"]
    assert main([*args, "--c3a-every", "4", "--out", str(out), *TINY, "--quiet"]) == 0
    return out


@pytest.fixture(scope="module")
def repro(sim: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A reproduce output as `reproduce videos` leaves it: videos/NAME.npz and NAME.toml."""
    out = tmp_path_factory.mktemp("repro")
    (out / "videos").mkdir()
    traj = load_npz(sim / "trajectories" / "episode_0000.npz")
    for name in ("S2_leaders_coa", "S4_leaders_followers_mixed"):
        save_npz(kept_trajectory(traj, 3, c3a_every=2), out / "videos" / f"{name}.npz")
        (out / "videos" / f"{name}.toml").write_text((sim / "config.toml").read_text())
    (out / "videos" / "S2_leaders_coa.mp4").write_bytes(b"")
    return out


def page_data(path: Path) -> dict:
    text = path.read_text(encoding="utf-8")
    m = re.search(r'<script type="application/json" id="crestrl-data">(.*?)</script>', text, re.S)
    assert m is not None
    return json.loads(m.group(1))


def decoded(data: dict, name: str, dtype: str) -> np.ndarray:
    return np.frombuffer(base64.b64decode(data[name]), dtype=dtype)


def test_view_of_a_simulate_run_holds_its_trajectory(sim: Path, tmp_path: Path, capsys) -> None:
    out = tmp_path / "pages" / "lf.html"  # the folder is created
    assert main(["view", str(sim), "--out", str(out)]) == 0
    assert "frames of" in capsys.readouterr().out
    traj = load_npz(sim / "trajectories" / "episode_0000.npz")
    data = page_data(out)
    assert data["steps"] == traj.steps.tolist()
    pos = decoded(data, "positions", "<f8").reshape(traj.positions.shape)
    assert np.array_equal(pos, traj.positions)  # bit for bit, so well within 1e-6
    states = decoded(data, "states", "i1").reshape(traj.states.shape)
    assert np.array_equal(states, traj.states)
    assert data["fields"]["sdf1"] is not None and data["fields"]["c3a"] is not None
    keys = {m["key"] for m in data["measures"]}
    assert {"arrived", "arrived_leaders", "clusters", "order", "leaders_ahead"} <= keys
    assert all(len(m["values"]) == traj.n_frames for m in data["measures"])
    html = out.read_text()
    assert "http://" not in html and "https://" not in html  # nothing to fetch
    assert data["scenario"]["name"] == "leaders_followers"


def test_the_clusters_are_the_reports():
    from crestrl.drawing.viewer import CONTACT_FACTOR
    from crestrl.reproduce.cases import CONTACT_FACTOR as REPORT

    assert CONTACT_FACTOR == REPORT


def test_view_episode_and_stride(sim: Path, tmp_path: Path) -> None:
    out = tmp_path / "ep1.html"
    assert main(["view", str(sim / "trajectories"), "--episode", "1", "--stride", "7",
                 "--out", str(out), "--title", "</script><b>x"]) == 0  # fmt: skip
    traj = load_npz(sim / "trajectories" / "episode_0001.npz")
    data = page_data(out)
    idx = frame_indices(traj.n_frames, 7)
    assert data["frames"] == idx and data["steps"] == traj.steps[idx].tolist()
    pos = decoded(data, "positions", "<f8").reshape(len(idx), traj.n_particles, 2)
    assert np.array_equal(pos, traj.positions[idx])
    assert data["title"] == "</script><b>x"  # escaped, the page still parses
    assert "<b>x" not in out.read_text().split("<script")[0]


def test_view_of_a_reproduce_output(repro: Path, tmp_path: Path) -> None:
    first, chosen = tmp_path / "first.html", tmp_path / "s4.html"
    assert main(["view", str(repro), "--out", str(first)]) == 0
    assert page_data(first)["title"] == "S2_leaders_coa"
    videos = repro / "videos"
    assert main(["view", str(videos), "--video", "S4_leaders_followers_mixed",
                 "--out", str(chosen)]) == 0  # fmt: skip
    traj = load_npz(videos / "S4_leaders_followers_mixed.npz")
    data = page_data(chosen)
    pos = decoded(data, "positions", "<f8").reshape(traj.positions.shape)
    assert np.array_equal(pos, traj.positions) and data["steps"] == traj.steps.tolist()
    assert data["scenario"]["name"] == "leaders_followers"  # the config beside it


def test_a_trajectory_without_fields_says_what_is_shown(sim: Path) -> None:
    traj = load_npz(sim / "trajectories" / "episode_0000.npz")
    bare = type(traj)(
        positions=traj.positions, velocities=traj.velocities, states=traj.states,
        kinds=traj.kinds, diameters=traj.diameters, steps=traj.steps, dt=traj.dt, box=traj.box,
    )  # fmt: skip
    html = viewer_html(bare)
    assert "the trajectory stores no C3a frames" in html
    assert "the trajectory stores no Sdf1 and no run config was found" in html
    with_config = viewer_html(bare, config=load_config(sim / "config.toml"))
    assert "computed from the run's config" in with_config


def test_kept_trajectory_keeps_the_shown_frames_and_some_c3a(sim: Path) -> None:
    traj = load_npz(sim / "trajectories" / "episode_0000.npz")
    kept = kept_trajectory(traj, 3, c3a_every=2)
    idx = frame_indices(traj.n_frames, 3)
    assert kept.steps.tolist() == traj.steps[idx].tolist()
    assert kept.c3a is not None and kept.c3a_frames is not None
    assert kept.c3a_frames[-1] == len(idx) - 1
    for i, f in enumerate(kept.c3a_frames):
        assert np.array_equal(kept.c3a[i], traj.c3a_at(idx[f]))


def _listing(root: Path) -> list[str]:
    return sorted(str(p.relative_to(root)) for p in root.rglob("*"))


@pytest.mark.parametrize(
    ("args", "fragment"),
    [
        (["{tmp}/nothing", "--out", "{tmp}/a.html"], "does not exist"),
        (["{tmp}", "--out", "{tmp}/a.html"], "holds no trajectories"),
        (["{sim}", "--episode", "5", "--out", "{tmp}/a.html"], "no trajectory of episode 5"),
        (["{sim}", "--video", "S2", "--out", "{tmp}/a.html"], "--video chooses a video"),
        (["{repro}", "--episode", "0", "--out", "{tmp}/a.html"], "choose one with --video"),
        (["{repro}", "--video", "S9", "--out", "{tmp}/a.html"], "no trajectory of video 'S9'"),
        (["{sim}", "--out", "{tmp}/a.png"], "must end in .html"),
        (["{sim}", "--out", "{tmp}/exists.html"], "pass --force"),
        (["{sim}", "--out", "{tmp}/dir.html"], "is a directory"),
        (["{sim}", "--out", "{tmp}/link.html", "--force"], "not a regular file"),
        (["{sim}", "--out", "{tmp}/exists.html", "--force"], "not a page of `crestrl view`"),
        (["{sim}/config.toml", "--out", "{tmp}/a.html"], "not a crestrl trajectory"),
        (["{sim}/config.toml", "--episode", "1", "--out", "{tmp}/a.html"], "is a file"),
    ],
)
def test_bad_input_one_line_nothing_written(sim, repro, tmp_path, capsys, args, fragment):
    (tmp_path / "exists.html").write_text("mine")
    (tmp_path / "dir.html").mkdir()
    (tmp_path / "link.html").symlink_to(tmp_path / "exists.html")
    filled = [a.format(tmp=tmp_path, sim=sim, repro=repro) for a in args]
    before = _listing(tmp_path)
    code = main(["view", *filled])
    err = capsys.readouterr().err
    assert code == 2, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and fragment in lines[0], err
    assert _listing(tmp_path) == before
    assert (tmp_path / "exists.html").read_text() == "mine"


def test_a_page_too_big_is_refused_before_writing(sim, tmp_path, capsys, monkeypatch):
    import crestrl.drawing.viewer as viewer

    monkeypatch.setattr(viewer, "MAX_PAGE_BYTES", 1000)
    assert main(["view", str(sim), "--out", str(tmp_path / "big" / "a.html")]) == 2
    assert "--stride K" in capsys.readouterr().err
    assert not (tmp_path / "big").exists()
    assert MAX_PAGE_BYTES > 100 * 2**20


def test_force_replaces_only_a_page_crestrl_wrote(sim, tmp_path):
    out = tmp_path / "p.html"
    assert main(["view", str(sim), "--out", str(out), "--episode", "1"]) == 0
    assert main(["view", str(sim), "--out", str(out)]) == 2
    assert main(["view", str(sim), "--out", str(out), "--force"]) == 0
    assert page_data(out)["title"].endswith("episode 0")


def test_the_page_names_its_run_relative_to_the_output_directory(sim: Path, tmp_path: Path) -> None:
    """Given absolute paths, and a page far from the run, the page names no folder of this
    machine: the trajectory is named inside the run's output directory."""
    out = tmp_path / "elsewhere" / "deep" / "lf.html"
    assert main(["view", str(sim.resolve()), "--out", str(out.resolve())]) == 0
    assert page_data(out)["source"] == "trajectories/episode_0000.npz"
    assert str(tmp_path.resolve()) not in out.read_text(encoding="utf-8")
    # a trajectory file given alone is named by itself
    npz = sim / "trajectories" / "episode_0000.npz"
    alone = tmp_path / "alone.npz"
    alone.write_bytes(npz.read_bytes())
    assert main(["view", str(alone.resolve()), "--out", str(out.resolve()), "--force"]) == 0
    assert page_data(out)["source"] == "alone.npz"
