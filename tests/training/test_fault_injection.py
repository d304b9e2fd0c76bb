"""kill -9 at random moments of a short training run, each resumed: the result is the twin's."""

import importlib.util
import random
import sys
from pathlib import Path

import pytest

SCRIPT = Path(__file__).parents[2] / "tools" / "fault_injection.py"


def _script():
    spec = importlib.util.spec_from_file_location("fault_injection", SCRIPT)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # its dataclasses look their module up there
    spec.loader.exec_module(module)
    return module


@pytest.mark.slow
def test_ten_kills_and_resumes_end_like_the_uninterrupted_twin(tmp_path):
    fi = _script()
    settings = [s for s in fi.SETTINGS if not s.startswith("train.total_env_steps")]
    settings.append("train.total_env_steps=12000")
    seed = random.SystemRandom().randrange(2**32)
    rng = random.Random(seed)
    twin = fi.twin_run(tmp_path / "twin", settings)
    window = fi.Window(twin)  # follows the load when it changes after the twin
    kills, k = 0, 0
    while kills < 10:
        res = fi.cycle(tmp_path / f"cycle_{k}", twin, settings, 5, rng, window)
        window.update(res)
        assert res.same, (seed, res.delays, res.differs, res.notes)
        kills += len(res.delays)
        k += 1
        # a resume often finishes before its drawn delay, so a cycle may land a single kill
        assert k <= 20, (
            f"only {kills} kills landed in {k} cycles (seed {seed}, scale {window.scale:.2f})"
        )
    print(f"fault-injection seed {seed}: {kills} kills in {k} cycles, identical to the twin")
