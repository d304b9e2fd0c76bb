"""Fingerprint of fixed-seed simulate and short train runs: sha256s to compare across changes.

Runs, each in a fresh ``python -m crestrl`` process and a temporary directory:

* ``simulate`` of two bundled scenarios with a fixed seed (the agent-based model);
* a short ``train`` (a few thousand env steps) of two scenarios -- ``single_leader`` (direction
  action, Gaussian angle noise) and ``single_leader_paper`` (angle action, OU noise) -- on both
  learner backends (``leader_agent.backend`` = ``torch`` and ``numba``).

and prints a JSON object mapping ``<run>/<file>`` to the sha256 of:

* ``summary.json`` of each simulate, without its wall-time fields (``wall_seconds``,
  ``steps_per_second``);
* every ``.pt`` file of a train's ``checkpoint/`` and ``final/`` (networks, targets, Adam state,
  noise, counters; the checkpoint also holds the replay memory);
* ``progress.csv`` and ``episodes.csv`` of each train, without the wall-time columns
  (``wall_seconds``, ``charts/steps_per_second``).

Two runs of the same code give the same JSON; a change that moves a number of any of these runs
changes it. Usage::

    python tools/fingerprint.py > before.json
    # ... change the code ...
    python tools/fingerprint.py > after.json && cmp before.json after.json
"""

from __future__ import annotations

import argparse
import csv
import hashlib
import io
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

WALL_KEYS = ("wall_seconds", "steps_per_second", "charts/steps_per_second")

SIMULATIONS = {
    "simulate_single_leader": ["single_leader", "--episodes", "16", "--seed", "11"],
    "simulate_leaders_followers": ["leaders_followers", "--episodes", "2", "--seed", "5"],
}

# A few thousand env steps with updates from early on, a checkpoint and a log row on the way.
_SHORT = [
    "train.n_worlds=4",
    "train.action_repeat=1",
    "train.episode_max_steps=300",
    "train.total_env_steps=3000",
    "train.checkpoint_every=4",
    "train.log_every=1000",
    "train.eval_every=0",
    "train.max_minutes=0",
    "leader_agent.memory_size=5000",
    "leader_agent.learning_starts=400",
    "leader_agent.batch_size=32",
    "leader_agent.updates_per_step=2",
    "leader_agent.hidden=[32, 32]",
]
TRAINS = {
    f"train_{scenario}_{backend}": (scenario, [*_SHORT, f"leader_agent.backend={backend!r}"])
    for scenario in ("single_leader", "single_leader_paper")
    for backend in ("torch", "numba")
}


def _sha(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def _summary_hash(path: Path) -> str:
    summary = json.loads(path.read_text())
    for key in WALL_KEYS:
        summary.pop(key, None)
    return _sha(json.dumps(summary, sort_keys=True).encode())


def _csv_hash(path: Path) -> str:
    rows = list(csv.DictReader(path.open(newline="")))
    keep = [k for k in (rows[0].keys() if rows else []) if k not in WALL_KEYS]
    out = io.StringIO()
    writer = csv.writer(out, lineterminator="\n")
    writer.writerow(keep)
    for row in rows:
        writer.writerow([row[k] for k in keep])
    return _sha(out.getvalue().encode())


def _crestrl(args: list[str]) -> None:
    env = {**os.environ, "PYTHONHASHSEED": "0"}
    cmd = [sys.executable, "-m", "crestrl", *args, "--quiet"]
    done = subprocess.run(cmd, env=env, capture_output=True, text=True, check=False)
    if done.returncode != 0:
        raise SystemExit(f"{' '.join(cmd)} failed ({done.returncode}):\n{done.stderr}")


def fingerprint(work: Path) -> dict[str, str]:
    """The sha256s described in the module docstring, keyed ``<run>/<file>``."""
    out: dict[str, str] = {}
    for name, args in SIMULATIONS.items():
        _crestrl(["simulate", *args, "--out", str(work / name)])
        out[f"{name}/summary.json"] = _summary_hash(work / name / "summary.json")
    for name, (scenario, overrides) in TRAINS.items():
        sets = [x for o in overrides for x in ("--set", o)]
        _crestrl(["train", scenario, *sets, "--seed", "3", "--out", str(work / name)])
        run = work / name
        for sub in ("checkpoint", "final"):
            for pt in sorted((run / sub).glob("*.pt")):
                out[f"{name}/{sub}/{pt.name}"] = _sha(pt.read_bytes())
        for log in ("progress.csv", "episodes.csv"):
            out[f"{name}/{log}"] = _csv_hash(run / log)
    return out


def main() -> None:
    argparse.ArgumentParser(description=__doc__.split("\n")[0]).parse_args()
    with tempfile.TemporaryDirectory(prefix="crestrl-fingerprint-") as tmp:
        result = fingerprint(Path(tmp))
    print(json.dumps(result, indent=1, sort_keys=True))


if __name__ == "__main__":
    main()
