"""
Train and evaluate DDPG on ``single_leader`` (Fig. 4 and S1)
============================================================

Paper 3.1: one leader cell learns, by deep deterministic policy gradient (DDPG), to reach a
placode by the Sdf1 gradient. This tutorial trains it with ``crestrl train``, evaluates it
against the agent-based model with ``crestrl evaluate`` and reads the two figures the paper
shows: the learned directions beside the gradient (Fig. 4) and the arrival steps of both
policies from the same starts (Fig. S1).
"""

# %%
# The bundled ``single_leader`` trains for 12 million env steps (about 4 minutes on a 2-core
# machine). The fast variant (``CRESTRL_TUTORIAL_FAST=1``, used by the docs build and the
# tests) trains for a few seconds only: its figures show a policy that has barely started to
# learn; the figures of a full run are below.
import json
import os
import shlex
from pathlib import Path

import matplotlib.image as mpimg
import matplotlib.pyplot as plt

from crestrl.cli import main


def crestrl(command: str) -> int:
    """Run ``crestrl COMMAND`` in this process, as typed in a shell; returns its exit code."""
    return main(shlex.split(command))


FAST = os.environ.get("CRESTRL_TUTORIAL_FAST") == "1"
OUT = Path(os.environ.get("CRESTRL_TUTORIAL_OUT", "runs/tutorials")) / "train"
budget = "--set train.total_env_steps=100000" if FAST else ""
run = OUT / "single_leader"

# %%
# Train
# -----
# A training run directory holds ``config.toml`` (resolved, with the seed), ``progress.csv``
# (the periodic evaluations), ``tb/`` (TensorBoard logs: ``tensorboard --logdir RUN/tb``),
# ``checkpoint/`` (``crestrl train --resume RUN`` continues a killed run exactly) and
# ``final/``, the trained networks.
code = crestrl(f"train single_leader --out {run} --seed 0 {budget} --force --quiet")
assert code == 0
print(sorted(p.name for p in run.iterdir()))

# %%
# Evaluate against the agent-based model
# --------------------------------------
# ``crestrl evaluate RUN`` runs the learned policy and the agent-based model from the same
# starts (episode k of the seed) and maps the learned directions on a 20 x 20 grid.
episodes = 20 if FAST else 10000
code = crestrl(f"evaluate {run} --episodes {episodes} --seed 2020 --quiet")
assert code == 0
summary = json.loads((run / "eval" / "summary.json").read_text())
for key in (
    "direction_error_deg",
    "mean_arrival_steps",
    "baseline_mean_arrival_steps",
    "mannwhitney_p",
    "arrived_fraction",
):
    print(f"{key:28s} {summary.get(key)}")

# %%
# How to read the numbers: ``direction_error_deg`` is the mean angle between the learned force
# direction and the Sdf1 gradient over the grid (the paper's Fig. 4 shows them agree; we ask
# for under 5 degrees). ``mean_arrival_steps`` of the learned policy and
# ``baseline_mean_arrival_steps`` of the model (the paper: 158.87 and 160.03) and the two-sided
# Mann-Whitney ``mannwhitney_p`` (paper: 0.148; above 0.05 means no detectable difference)
# compare the arrival steps; ``arrived_fraction`` is the share of starts that arrived.
#
# The two figures ``crestrl evaluate`` wrote:
fig, axes = plt.subplots(1, 2, figsize=(11, 4.6))
for ax, name in zip(axes, ("fig4_directions.png", "figS1_arrival_steps.png"), strict=True):
    ax.imshow(mpimg.imread(run / "eval" / name))
    ax.set_axis_off()
    ax.set_title(name)
fig.tight_layout()
plt.show()

# %%
# In Fig. 4 every arrow is the learned direction at one grid point over the Sdf1 field: after
# full training they point at the placode and lie on the gradient (errors are largest near the
# walls, where the cell rarely is). In Fig. S1 the histograms of arrival steps of DDPG and of
# the agent-based model lie on each other. A full run (``crestrl reproduce``, kept in
# :doc:`/results/report`) gave:
#
# .. image:: /results/fig4/fig4_directions.png
#    :width: 45%
#
# .. image:: /results/figS1/figS1_arrival_steps.png
#    :width: 45%
#
# ``crestrl reproduce fig4 figS1 --out DIR`` trains and evaluates in one go and writes both
# figures with the claims they test (see the next tutorial).
