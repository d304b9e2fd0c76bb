"""
Change a parameter and compare
==============================

Every value of a scenario is a config key, and ``--set section.key=value`` overrides any of
them on the command line (checked like the file: a bad value is refused in one line). This
tutorial runs the agent-based model on ``single_leader`` for several self-driven force gains
A0 (``physics.force_gain``) and compares the arrival steps with what the physics predicts: a
free cell under a constant force reaches the terminal speed A0 tau / m, so the time to cover
a distance scales as 1 / A0.

.. note::

   **Sweeps.** A ``crestrl sweep`` command, which runs such a grid of overrides in one call
   and collects the results in one table, is being added. Once it exists it replaces the loop
   below, and this tutorial will use it. Until then a loop over ``--set`` does the same.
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
from crestrl.config import load_config  # noqa: E402
from crestrl.experiments import simulate  # noqa: E402
from crestrl.policies import GradientPolicy  # noqa: E402

cfg = load_config("single_leader", ["physics.force_gain=0.8"])
res = simulate(cfg, lambda world: GradientPolicy(world.w_local), episodes=EPISODES, seed=7)
print(res.summary()["mean_arrival_steps"], "steps, as the run above:", means[0.8])
