"""kill -9 at each file-system step of a run's start-up, continued as fault injection does."""

import importlib.util
import sys
from pathlib import Path

import pytest

SCRIPT = Path(__file__).parents[2] / "tools" / "kill_points.py"


def _script():
    spec = importlib.util.spec_from_file_location("kill_points", SCRIPT)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    return module


@pytest.mark.slow
def test_kills_before_the_config_is_written_end_like_the_twin(tmp_path):
    # Killed before config.toml is in place, a run is started again with --force (as
    # tools/fault_injection.py does). A kill between the marker's temporary and its rename
    # left a directory --force refused as not crestrl's; every step from the run
    # directory's creation to config.toml's is tried here.
    kp = _script()
    twin = tmp_path / "twin"
    twin.mkdir()
    steps = kp.steps_of(tmp_path, twin, kp.train_args(twin / "run", kp.SETTINGS))
    first = next(i for i, s in enumerate(steps, 1) if s == "mkdir run")
    last = next(i for i, s in enumerate(steps, 1) if s.endswith("-> run/config.toml"))
    prints = kp.fingerprint(twin / "run")
    for n in range(first + 1, last + 1):
        same, note = kp.try_kill(tmp_path, prints, kp.SETTINGS, n)
        assert same, (n, steps[n - 1], note)
