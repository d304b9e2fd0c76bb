"""``crestrl bench`` section ``numerics``: what portable numerics (``numerics.portable``,
:mod:`crestrl.numerics`) costs, as the ratio of portable to native time per step.

The mode belongs to a process, so every sample runs in a fresh ``python -m`` process of its
mode, native and portable in alternation; each times a fixed number of steps after a warm-up
(compilation and the replay memory's first fill are not timed): training steps of
``single_leader`` on each learner backend (the settings of the ``train`` section), and world
steps of ``leaders_coa`` on the paper's C3a fields (the FTCS kernels, compiled without FMA
contraction in the mode).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from crestrl.bench import timing
from crestrl.bench.settings import BenchSettings, Progress, Section
from crestrl.bench.train import TRAIN_SETTINGS

__all__ = ["CASES", "SECTION", "SUMMARY_KEYS", "run"]

#: The timed cases: name -> (what, steps at the full level).
CASES: dict[str, tuple[str, int]] = {
    "train_torch": ("training steps of single_leader, backend torch", 2000),
    "train_numba": ("training steps of single_leader, backend numba", 2000),
    "world_c3a": ("world steps of leaders_coa on the paper's C3a fields", 200),
}

#: The summary keys of bench.json this section fills (``portable_cost``: the largest ratio).
SUMMARY_KEYS = ("portable_cost", *(f"portable_cost_{c}" for c in CASES))


def probe(case: str, steps: int, portable: bool, workdir: str) -> float:
    """Seconds per step of ``case`` in this process (whose mode must be ``portable``)."""
    import numpy as np

    from crestrl.config import load_config
    from crestrl.threads import limit_threads

    limit_threads(1)
    mode = f"numerics.portable={str(portable).lower()}"
    if case.startswith("train_"):
        from crestrl.training.trainer import Trainer

        backend = case.removeprefix("train_")
        cfg = load_config(
            "single_leader", [*TRAIN_SETTINGS, f"leader_agent.backend={backend}", mode]
        )
        trainer = Trainer(cfg, Path(workdir))
        while not trainer.agents["leader"].ready:
            trainer.step()
        for _ in range(steps // 4):
            trainer.step()
        t0 = time.perf_counter()
        for _ in range(steps):
            trainer.step()
        return (time.perf_counter() - t0) / steps
    from crestrl.world import World

    world = World(load_config("leaders_coa", [mode]), 1)
    rng = np.random.default_rng(0)
    sensing = world.reset([rng])
    n = world.n_cells
    psi = rng.uniform(0.0, 2.0 * np.pi, size=(steps + steps // 4, 1, n))
    dirs = np.stack([np.cos(psi), np.sin(psi)], axis=-1)
    t0 = 0.0
    for i, d in enumerate(dirs):
        if i == steps // 4:
            t0 = time.perf_counter()
        world.step(d, sensing)
        sensing = world.sense()
        if world.ended[0]:
            sensing = world.reset([rng])
    return (time.perf_counter() - t0) / steps


def _sample(case: str, steps: int, portable: bool) -> float:
    from crestrl import numerics

    env = numerics.switched(portable, os.environ)
    env["OMP_NUM_THREADS"] = "1"
    with tempfile.TemporaryDirectory(prefix="crestrl-bench-") as tmp:
        code = (
            "import json, sys; from crestrl.bench.numerics import probe; "
            "print(json.dumps(probe(sys.argv[1], int(sys.argv[2]), sys.argv[3] == '1', "
            "sys.argv[4])))"
        )
        done = subprocess.run(
            [sys.executable, "-c", code, case, str(steps), "1" if portable else "0", tmp],
            env=env,
            capture_output=True,
            text=True,
        )
    if done.returncode != 0:
        raise RuntimeError(f"bench numerics {case}: {done.stderr.strip().splitlines()[-1:]}")
    return float(json.loads(done.stdout.strip().splitlines()[-1]))


def run(s: BenchSettings, progress: Progress) -> dict[str, Any]:
    """Seconds per step, native and portable in alternation; their ratio per case."""
    scale = {"full": 1.0, "quick": 0.25}.get(s.level, 0.01)
    repeats = {"full": 5, "quick": 3}.get(s.level, 1)
    rows, ratios, summary = [], [], {}
    for case, (what, full_steps) in CASES.items():
        steps = max(5, int(full_steps * scale))
        native: list[float] = []
        portable: list[float] = []
        for k in range(repeats):
            progress(f"numerics: {case} sample {k + 1}/{repeats}")
            native.append(_sample(case, steps, False))
            portable.append(_sample(case, steps, True))
        rows.append(timing.row(f"{what}, native", "s/step", native))
        rows.append(timing.row(f"{what}, portable", "s/step", portable))
        ratios.append(timing.ratio(f"{case}: portable / native (time per step)", portable, native))
        summary[f"portable_cost_{case}"] = ratios[-1]["median"]
    summary["portable_cost"] = max(summary.values())
    return timing.measured(
        "one process per sample and mode; steps timed after a warm-up; one thread",
        rows,
        ratios,
        **summary,
    )


#: The section as ``crestrl bench`` runs it.
SECTION = Section("numerics", "What portable numerics costs", SUMMARY_KEYS, run)
