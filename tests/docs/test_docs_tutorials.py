"""Every tutorial of docs/tutorials runs to the end with its small budgets
(``CRESTRL_TUTORIAL_FAST=1``), so an example that no longer works fails the suite. The scripts
check their own results (``assert``) as they go."""

from __future__ import annotations

import importlib.util
import os
import subprocess
import sys
from pathlib import Path

import pytest

TUTORIALS = Path(__file__).resolve().parents[2] / "docs" / "tutorials"
SCRIPTS = sorted(TUTORIALS.glob("*.py"))
# Tutorials that need an optional extra: skipped, with the reason, when it is missing.
NEEDS = {"clients_sb3_torchrl.py": ("stable_baselines3", "torchrl")}


def test_the_tutorials_are_found():
    assert len(SCRIPTS) >= 6
    assert {p.name for p in SCRIPTS} >= set(NEEDS)


@pytest.mark.parametrize("script", SCRIPTS, ids=lambda p: p.stem)
def test_tutorial_runs(script, tmp_path):
    missing = [m for m in NEEDS.get(script.name, ()) if importlib.util.find_spec(m) is None]
    if missing:
        pytest.skip(f"needs {', '.join(missing)} (pip install -c constraints.txt -e '.[clients]')")
    env = {
        **os.environ,
        "CRESTRL_TUTORIAL_FAST": "1",
        "CRESTRL_TUTORIAL_OUT": str(tmp_path / "out"),
        "MPLBACKEND": "Agg",
    }
    done = subprocess.run(
        [sys.executable, str(script)],
        cwd=tmp_path,
        env=env,
        capture_output=True,
        text=True,
        timeout=600,
        check=False,
    )
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-3000:]
    assert not list(tmp_path.glob("runs")), "a tutorial wrote outside CRESTRL_TUTORIAL_OUT"
