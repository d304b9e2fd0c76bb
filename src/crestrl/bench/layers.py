"""The ``threading_layer`` part of the ``envs`` section: the compiled batched kernels under
numba's default threading layer (GNU OpenMP where TBB is missing) and under the fork-safe layer
crestrl asks for (``crestrl._numba_setup.configure_threading``), one fresh process per sample
(:mod:`crestrl.bench.layer_probe`), and whether a process forked after the kernels ran
survives."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from typing import Any

from crestrl.bench import timing
from crestrl.bench.diffusion import C3A_SUBSTEPS
from crestrl.bench.settings import BenchSettings, Progress

__all__ = ["SUMMARY_KEYS", "THREADING_LAYERS", "run"]

#: numba's own choice (what crestrl used before) against the one crestrl asks for now.
THREADING_LAYERS = ("default", "forksafe")

#: The summary keys of bench.json this part fills (through the envs section).
SUMMARY_KEYS = ("forksafe_layer_cost",)


def run(s: BenchSettings, progress: Progress) -> dict[str, Any]:
    """numba's default threading layer against the fork-safe one, in alternating processes."""
    if not hasattr(os, "fork"):
        return timing.skipped("os.fork is not available on this platform")
    samples: dict[str, list[dict[str, Any]]] = {layer: [] for layer in THREADING_LAYERS}
    args = [str(s.layer_steps), str(s.layer_calls), str(s.batch_worlds)]
    for k in range(s.layer_rounds):
        for layer in THREADING_LAYERS:
            progress(f"envs: threading layer {layer} {k + 1}/{s.layer_rounds}")
            env = {**os.environ, "NUMBA_THREADING_LAYER": layer}
            done = subprocess.run(
                [sys.executable, "-m", "crestrl.bench.layer_probe", *args],
                env=env,
                capture_output=True,
                text=True,
                check=False,
            )
            if done.returncode != 0:
                tail = (done.stderr.strip().splitlines() or ["no output"])[-1]
                return timing.skipped(f"the {layer!r} probe failed: {tail}")
            samples[layer].append(json.loads(done.stdout.strip().splitlines()[-1]))
    names = {layer: samples[layer][0]["layer"] for layer in THREADING_LAYERS}
    rows: list[dict[str, Any]] = []
    ratios: list[dict[str, Any]] = []
    cost: dict[str, float] = {}
    threads = sorted(samples[THREADING_LAYERS[0]][0]["env"], key=int)
    for kind, what, scale in (
        ("env", f"BatchEnv step, single_leader, {s.batch_worlds} worlds", 1e3),
        ("c3a", f"batched C3a step ({C3A_SUBSTEPS} substeps), {s.batch_worlds} worlds", 1e3),
    ):
        for t in threads:
            series = {
                layer: [scale * x[kind][t] for x in samples[layer]] for layer in THREADING_LAYERS
            }
            for layer in THREADING_LAYERS:
                rows.append(
                    timing.row(
                        f"{what}, {t} thread(s), {layer} ({names[layer]})", "ms", series[layer]
                    )
                )
            ratio = timing.ratio(
                f"{what}, {t} thread(s): {THREADING_LAYERS[1]} / {THREADING_LAYERS[0]} (time)",
                series[THREADING_LAYERS[1]],
                series[THREADING_LAYERS[0]],
            )
            ratios.append(ratio)
            cost[f"{kind}, {t} thread(s)"] = ratio["median"]
    return {
        "status": "ok",
        "unit": f"milliseconds per call, each sample a fresh process with NUMBA_THREADING_LAYER "
        f"set ({', '.join(f'{k} = {v}' for k, v in names.items())}), layers alternating",
        "layers": names,
        "fork_after_step_ok": {
            layer: all(x["fork_ok"] for x in samples[layer]) for layer in THREADING_LAYERS
        },
        "rows": rows,
        "ratios": ratios,
        "summary": {"forksafe_layer_cost": cost},
    }
