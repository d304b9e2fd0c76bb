"""
Change a parameter and compare
==============================

Every value of a scenario is a config key, and ``--set section.key=value`` overrides any of
them on the command line (checked like the file: a bad value is refused in one line). This
tutorial runs the agent-based model on ``single_leader`` for several self-driven force gains
A0 (``physics.force_gain``) and compares the arrival steps with what the physics predicts: a
free cell under a constant force reaches the terminal speed A0 tau / m, so the time to cover
a distance scales as 1 / A0.

The loop below shows what one comparison is made of; ``crestrl sweep`` (at the end) runs
a whole grid of overrides, trains and evaluates every combination with several training
seeds, and collects the results in one table.
"""

# %%
import json
import os
import shlex
from pathlib import Path

import matplotlib.pyplot as plt

from crestrl.cli import main


def crestrl(command: str) -> int:
    """Run ``crestrl COMMAND`` in this process, as typed in a shell; returns its exit code."""
    return main(shlex.split(command))


FAST = os.environ.get("CRESTRL_TUTORIAL_FAST") == "1"
OUT = Path(os.environ.get("CRESTRL_TUTORIAL_OUT", "runs/tutorials")) / "compare"
EPISODES = 30 if FAST else 1000
GAINS = [0.2, 0.4, 0.8]  # the paper's A0 is 0.4

# %%
# One run directory per value. The same ``--seed`` gives every run the same starts (episode k
# of the seed), so the comparison is paired, start by start. In a shell this is
# ``for a in 0.2 0.4 0.8; do crestrl simulate single_leader --set physics.force_gain=$a ...; done``.
means = {}
for gain in GAINS:
    out = OUT / f"force_gain_{gain}"
    code = crestrl(
        f"simulate single_leader --episodes {EPISODES} --seed 7 "
        f"--set physics.force_gain={gain} --out {out} --force --quiet"
    )
    assert code == 0
    summary = json.loads((out / "summary.json").read_text())
    means[gain] = summary["mean_arrival_steps"]
    # each run keeps its resolved config: the override is recorded beside the results
    assert f"force_gain = {gain}" in (out / "config.toml").read_text()

for gain, mean in means.items():
    print(f"A0 = {gain}: mean arrival {mean:.1f} steps; A0 x steps = {gain * mean:.1f}")

# %%
# Twice the force, half the time: A0 times the mean arrival step stays nearly constant (the
# start-up to the terminal speed and the wall contacts add a little).
assert means[0.2] > means[0.4] > means[0.8]

fig, ax = plt.subplots(figsize=(5, 4))
ax.plot(GAINS, [means[g] for g in GAINS], "o-", label="agent-based model")
ax.plot(GAINS, [means[0.4] * 0.4 / g for g in GAINS], "k--", lw=0.8, label="~ 1 / A0")
ax.set(xlabel="physics.force_gain (A0)", ylabel="mean arrival steps", title="single_leader")
ax.legend()
plt.show()

# %%
# The same from Python: :func:`crestrl.config.load_config` takes the overrides as a list, and
# :func:`crestrl.experiments.simulate` runs them without writing anything.
from crestrl.config import load_config
from crestrl.experiments import simulate
from crestrl.policies import GradientPolicy

cfg = load_config("single_leader", ["physics.force_gain=0.8"])
res = simulate(cfg, lambda world: GradientPolicy(world.w_local), episodes=EPISODES, seed=7)
print(res.summary()["mean_arrival_steps"], "steps, as the run above:", means[0.8])

# %%
# A sweep: every combination of the ``--grid`` values, each trained from ``--seeds`` seeds
# (spawned from the root seed) and evaluated against the agent-based model on the same starts,
# each a normal run directory under ``--out``; ``sweep.csv`` has one row per run, ``sweep.md``
# the mean and spread over seeds, ``sweep.png`` each metric against each swept key. Rerunning
# the same command finishes only the runs that are missing. ``--executor ray`` runs the same
# trials on Ray (docs: Beyond one machine).
import csv
import subprocess
import sys

SWEEP = OUT / "sweep"
budget = (
    "--set train.total_env_steps=1200 --set train.n_worlds=4 --set episode.max_steps=120 "
    "--set leader_agent.learning_starts=40 --set leader_agent.batch_size=32"
    if FAST
    else ""
)
# The local executor runs each trial in a fresh worker process (started with spawn, which
# imports the calling script again), so from a script run the sweep as its own command (or
# call it under ``if __name__ == "__main__":``).
command = (
    f"sweep single_leader --grid physics.force_gain=0.4,0.8 --seeds 2 {budget} "
    f"--eval-episodes {EPISODES} --jobs 1 --out {SWEEP} --force --quiet"
)
subprocess.run([sys.executable, "-m", "crestrl", *shlex.split(command)], check=True)
with open(SWEEP / "sweep.csv", newline="") as fh:
    rows = list(csv.DictReader(fh))
assert len(rows) == 4  # 2 values x 2 seeds
for row in rows:
    print(row["physics.force_gain"], row["seed"], row["mean_arrival_steps"])
