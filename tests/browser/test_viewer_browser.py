"""`crestrl view` pages in headless Chromium: they play without a script error, and the
positions they draw at a frame are the trajectory file's (to 1e-6), on a `simulate
--save-trajectories` run and on a `reproduce` video run."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from crestrl.cli import main
from crestrl.drawing.viewer import frame_indices
from crestrl.io.trajectory import load_npz

pytestmark = pytest.mark.browser

TOL = 1e-6
TINY = ["--set", "leaders.count=3", "--set", "followers.count=4", "--set", "episode.max_steps=150"]


@pytest.fixture(scope="module")
def pages(tmp_path_factory: pytest.TempPathFactory) -> dict[str, tuple[Path, Path, int]]:
    """name -> (page, trajectory file, stride) for a simulate run and reproduce videos."""
    base = tmp_path_factory.mktemp("viewer")
    sim = base / "sim"
    args = ["simulate", "leaders_followers", "--episodes", "1", "--save-trajectories", "1"]
    assert main([*args, "--c3a-every", "10", "--out", str(sim), *TINY, "--quiet"]) == 0
    rep = base / "rep"
    assert main(["reproduce", "videos", "--budget", "tiny", "--rule-only", "--out", str(rep)]) == 0
    out: dict[str, tuple[Path, Path, int]] = {}
    videos = rep / "videos"
    for name, run, extra, traj, stride in (
        ("simulate", sim, [], sim / "trajectories" / "episode_0000.npz", 1),
        ("simulate_stride", sim, ["--stride", "7"], sim / "trajectories" / "episode_0000.npz", 7),
        ("reproduce_3_2", rep, ["--video", "S2_leaders_coa"], videos / "S2_leaders_coa.npz", 1),
        ("reproduce_3_3", rep, ["--video", "S4_leaders_followers_mixed"],
         videos / "S4_leaders_followers_mixed.npz", 1),
        ("reproduce_cil", rep, [], videos / "S1_leaders_cil.npz", 1),
    ):  # fmt: skip
        page = base / f"{name}.html"
        assert main(["view", str(run), "--out", str(page), *extra]) == 0
        out[name] = (page, traj, stride)
    return out


def _drawn_ink(browser) -> int:
    """Pixels of the canvas that differ from its first pixel (something was drawn)."""
    return browser.run(
        """const c = document.getElementById('box');
        const d = c.getContext('2d').getImageData(0, 0, c.width, c.height).data;
        let n = 0;
        for (let i = 0; i < d.length; i += 4)
          if (d[i] !== d[0] || d[i + 1] !== d[1] || d[i + 2] !== d[2]) n++;
        return n;"""
    )


@pytest.mark.parametrize("name", ["simulate", "simulate_stride", "reproduce_3_2", "reproduce_3_3"])
def test_the_page_draws_the_file_positions(browser, pages, name):
    page, path, stride = pages[name]
    traj = load_npz(path)
    errors = browser.open(page.as_uri())
    assert errors == []
    viewer = "window.crestrlViewer"
    assert browser.run(f"return {viewer}.errors") == []
    frames = frame_indices(traj.n_frames, stride)
    assert browser.run(f"return {viewer}.nFrames") == len(frames)
    assert browser.run(f"return {viewer}.steps") == traj.steps[frames].tolist()
    for k in sorted({0, len(frames) // 3, len(frames) // 2, len(frames) - 1}):
        step = browser.run(f"return {viewer}.goto({k})")
        assert step == int(traj.steps[frames[k]]) == browser.run(f"return {viewer}.step")
        drawn = browser.run(f"return {viewer}.positions()")
        assert len(drawn) == traj.n_particles
        want = traj.positions[frames[k]]
        removed = traj.states[frames[k]] == 2
        for i, p in enumerate(drawn):
            if removed[i] and traj.kinds[i] != 2:
                assert p is None, (name, k, i)
                continue
            assert p is not None, (name, k, i)
            assert np.max(np.abs(np.asarray(p) - want[i])) <= TOL, (name, k, i, p, want[i])
        assert _drawn_ink(browser) > 100
    browser.screenshot(f"viewer_{name}_end")
    for field in browser.run(f"return {viewer}.fields"):
        browser.run(f"{viewer}.setField(arguments[0])", field)
        assert browser.run(f"return {viewer}.field") == field
    browser.run(f"{viewer}.goto(0)")
    browser.screenshot(f"viewer_{name}_start")
    assert browser.errors() == []


def test_play_pause_and_a_missing_field(browser, pages):
    page, _, _ = pages["reproduce_3_3"]
    assert browser.open(page.as_uri()) == []
    viewer = "window.crestrlViewer"
    browser.run(f"{viewer}.goto(0); {viewer}.play()")
    browser.driver.execute_async_script(
        "const done = arguments[arguments.length - 1]; setTimeout(done, 700);"
    )
    assert browser.run(f"return {viewer}.frame") > 0
    browser.run(f"{viewer}.pause()")
    assert browser.run(f"return {viewer}.playing") is False
    frame = browser.run(f"return {viewer}.frame")  # the slider follows the frame
    assert browser.run("return Number(document.getElementById('slider').value)") == frame
    # S1 (no CoA) stores no C3a: the page says so and refuses to show it
    page, path, _ = pages["reproduce_cil"]
    assert load_npz(path).c3a is None
    assert browser.open(page.as_uri()) == []
    assert browser.run(f"return {viewer}.fields") == ["sdf1", "none"]
    message = browser.run(
        f"try {{ {viewer}.setField('c3a'); return ''; }} catch (e) {{ return e.message; }}"
    )
    assert "stores no C3a frames" in message
    assert "stores no C3a frames" in browser.run("return document.body.innerText")
    assert browser.errors() == []


KEPT = Path(__file__).resolve().parents[2] / "docs" / "results" / "viewers"


@pytest.mark.parametrize("page", sorted(p.name for p in KEPT.glob("*.html")))
def test_the_kept_viewers_the_docs_embed_play(browser, page):
    """The pages docs/results/viewers.md embeds open without a script error, hold their
    frames and draw them; the positions they draw are finite and inside the box."""
    assert browser.open((KEPT / page).as_uri()) == []
    viewer = "window.crestrlViewer"
    assert browser.run(f"return {viewer}.errors") == []
    n = browser.run(f"return {viewer}.nFrames")
    assert n > 100
    for k in (0, n // 2, n - 1):
        browser.run(f"{viewer}.goto({k})")
        drawn = [p for p in browser.run(f"return {viewer}.positions()") if p is not None]
        assert drawn and all(0 <= x <= 10 and 0 <= y <= 10 for x, y in drawn), (page, k)
        assert _drawn_ink(browser) > 100
    assert browser.errors() == []
