"""`crestrl bench` end to end on its smallest settings: every section and key, no speed checks."""

import json
import subprocess
import sys

import pytest

from crestrl.bench import collective, envs, train, video
from crestrl.bench.registry import REGISTRY, SECTIONS
from crestrl.bench.settings import LEVELS
from crestrl.cli import main

REQUIRED_KEYS = (
    "diffusion_speedup_f64",
    "diffusion_speedup_f32",
    "c3a_step_ms_f64",
    "c3a_step_ms_f32",
    "batched_per_world_ratio",
    "train_speedup_vs_sb3",
    "scaling_exponent_cells",
    "env_steps_per_second",
)


def _run(*args):
    return subprocess.run(
        [sys.executable, "-m", "crestrl", *args], capture_output=True, text=True, timeout=300
    )


def test_smoke_bench_writes_every_key_and_the_table(tmp_path):
    out = tmp_path / "bench"
    assert main(["bench", "--smoke", "--out", str(out), "--quiet"]) == 0
    result = json.loads((out / "bench.json").read_text())
    for key in REQUIRED_KEYS:
        assert key in result, key
    declared = [key for section in REGISTRY.values() for key in section.summary_keys]
    assert len(declared) == len(set(declared))
    # One registry: every top-level key besides these is a declared summary key.
    frame = {"format", "level", "created", "seconds", "environment", "settings", "sections"}
    assert set(result) - frame - {"command"} == set(declared)
    # Every section ran its real code path.
    assert [result["sections"][s]["status"] for s in SECTIONS] == ["ok"] * len(SECTIONS)
    for key in REQUIRED_KEYS[:5]:
        assert isinstance(result[key], float) and result[key] > 0, key
    assert isinstance(result["scaling_exponent_cells"], float)  # no bound: smoke samples are few
    sps = result["env_steps_per_second"]
    assert set(sps) == set(envs.ENV_SCENARIOS)
    assert all(len(v) == 2 and min(v.values()) > 0 for v in sps.values())
    # SB3 is optional: a number with it, null (and a skipped row saying why) without it.
    train_sec = result["sections"]["train"]
    if result["environment"]["stable_baselines3"] is None:
        assert result["train_speedup_vs_sb3"] is None
        assert train_sec["rows"][-1]["status"] == "skipped"  # after the two crestrl backends
    else:
        assert result["train_speedup_vs_sb3"] > 0
    scaling = result["sections"]["scaling"]
    assert [r["cells"] for r in scaling["rows"]] == [1, 10, 50, 200, 500]
    assert "N >= 10" in scaling["fit"]
    assert set(result["c3a_step_ms_by_grid"]) == {"51", "101", "201"}
    for row in result["sections"]["diffusion"]["rows"]:
        assert row["min"] <= row["median"] <= row["max"]
    env = result["environment"]
    assert env["cpu_count"] >= 1 and env["numpy"] and env["numba"]
    assert result["settings"]["level"] == "smoke"
    assert result["settings"]["train_settings"] == train.TRAIN_SETTINGS
    video_sec = result["sections"]["video"]
    assert [r["unit"] for r in video_sec["rows"]] == ["frames/s"] * 5
    assert result["video_frames_per_second"] > 0 and result["video_speedup_vs_matplotlib"] > 0
    coll = result["sections"]["collective"]
    setups = {(r["scenario"], r["setup"]) for r in coll["rows"]}
    assert setups == {
        (sc, k) for sc in collective.COLLECTIVE_SCENARIOS for k in collective.C3A_SETUPS
    }
    assert result["collective_train_speedup"] > 0 and result["c3a_direction_error_deg"] >= 0
    assert set(result["c3a_direction_errors_deg"]) == {
        f"{sc}/{k}"
        for sc in collective.COLLECTIVE_SCENARIOS
        for k in collective.C3A_SETUPS
        if k != "paper fields"
    }
    md = (out / "bench.md").read_text()
    assert md.startswith("# crestrl bench (smoke)")
    for section in REGISTRY.values():
        assert f"## {section.title}" in md
    assert "| `train_speedup_vs_sb3` |" in md


def test_train_section_without_sb3_is_recorded_as_skipped(monkeypatch):
    monkeypatch.setattr(train, "_sb3_missing", lambda: "stable-baselines3 is not installed")
    section = train.run(LEVELS["smoke"], lambda message: None)
    assert section["summary"] == {
        "train_speedup_vs_sb3": None,
        "train_speedup_vs_sb3_numba": None,
        "train_speedup_vs_sb3_torch": None,
    }
    # crestrl's own rates (both learner backends) are still measured
    assert section["rows"][0]["median"] > 0 and section["rows"][1]["median"] > 0
    assert section["rows"][2] == {
        "name": "Stable-Baselines3 DDPG",
        "status": "skipped",
        "reason": "stable-baselines3 is not installed",
    }
    assert section["ratios"] == []


def test_video_section_without_the_video_extra_is_recorded_as_skipped(monkeypatch):
    monkeypatch.setattr(video, "_video_missing", lambda: "the video extra is not installed")
    section = video.run(LEVELS["smoke"], lambda message: None)
    assert section == {"status": "skipped", "reason": "the video extra is not installed"}


def test_only_selected_sections_run(tmp_path):
    out = tmp_path / "b"
    assert main(["bench", "--smoke", "--only", "scaling", "--out", str(out), "--quiet"]) == 0
    result = json.loads((out / "bench.json").read_text())
    assert result["sections"]["diffusion"]["status"] == "skipped"
    assert result["diffusion_speedup_f64"] is None
    assert result["scaling_exponent_cells"] is not None
    assert "Skipped: not selected (--only)." in (out / "bench.md").read_text()


@pytest.mark.parametrize(
    ("args", "fragment"),
    [
        (["--only", "gpu"], "--only 'gpu'"),
        (["--quick", "--smoke"], "exclude each other"),
        (["--repeats", "3"], "unrecognized arguments"),
    ],
)
def test_bad_bench_input_one_line_exit_2(tmp_path, args, fragment):
    out = tmp_path / "out"
    proc = _run("bench", *args, "--out", str(out))
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    assert fragment in lines[0]
    assert "Traceback" not in proc.stderr
    assert not out.exists()


def test_existing_bench_output_needs_force(tmp_path):
    out = tmp_path / "b"
    out.mkdir()
    (out / "keep.txt").write_text("keep")
    proc = _run("bench", "--smoke", "--out", str(out))
    assert proc.returncode == 2
    assert proc.stderr.count("\n") == 1 and "--force" in proc.stderr
    assert "Traceback" not in proc.stderr
    assert sorted(p.name for p in out.iterdir()) == ["keep.txt"]
