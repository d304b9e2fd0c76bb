"""
Simulate the agent-based model and open a trajectory
====================================================

The :term:`agent-based model` is the paper's "theoretical solution": every neural crest cell points
its self-driven force along the chemical gradient it senses. This tutorial runs it on
``single_leader`` (paper 3.1) and on ten leaders with co-attraction (``leaders_coa``, paper
3.2), reads what ``crestrl simulate`` wrote, and opens a saved trajectory with ASE and OVITO.
"""

# %%
# Where the outputs go and how big the run is. ``CRESTRL_TUTORIAL_FAST=1`` (the docs build and
# the tests) makes the budgets small; run by hand, the script uses the full ones.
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
OUT = Path(os.environ.get("CRESTRL_TUTORIAL_OUT", "runs/tutorials")) / "simulate"
EPISODES = 50 if FAST else 2000

# %%
# Run the model from the command line
# -----------------------------------
# ``crestrl(...)`` is the ``crestrl`` command called in-process: the string is exactly what you
# would type after ``crestrl`` in a shell. Each run directory gets the resolved ``config.toml``
# (with the seed), ``run.json``, ``summary.json`` and ``arrivals.csv``; ``--save-trajectories K``
# keeps the first K episodes as ``.npz`` and extended XYZ.
single = OUT / "single_leader"
code = crestrl(
    f"simulate single_leader --episodes {EPISODES} --seed 1 --save-trajectories 1 "
    f"--out {single} --force --quiet"
)
assert code == 0

summary = json.loads((single / "summary.json").read_text())
print(
    f"mean arrival {summary['mean_arrival_steps']:.1f} steps over {summary['episodes']} "
    f"episodes, arrived fraction {summary['arrived_fraction']:.3f} (paper: 160.03 steps)"
)
assert summary["arrived_fraction"] > 0.95

# %%
# The same for ten leaders that secrete C3a and follow it a little (``w_local = 0.3``), with the
# C3a field stored every 20 frames for plots and videos (``crestrl render``).
coa = OUT / "leaders_coa"
code = crestrl(
    "simulate leaders_coa --episodes 1 --seed 1 --save-trajectories 1 --c3a-every 20 "
    f"--out {coa} --force --quiet"
)
assert code == 0
print(sorted(p.name for p in (coa / "trajectories").iterdir()))

# %%
# Read a trajectory in Python
# ---------------------------
# :func:`crestrl.io.trajectory.load_npz` gives a :class:`~crestrl.io.trajectory.Trajectory`:
# ``positions`` (T, N, 2) of every particle, NC cells first and the placodes last, ``kinds``
# and per-frame ``states`` (moving, arrived, removed), and the fields it kept.
from crestrl.io.trajectory import load_npz
from crestrl.kinds import LEADER, PLACODE

traj = load_npz(coa / "trajectories" / "episode_0000.npz")
print(
    f"{traj.positions.shape[0]} frames, {traj.positions.shape[1]} particles, "
    f"C3a stored at {0 if traj.c3a is None else len(traj.c3a)} frames"
)

fig, ax = plt.subplots(figsize=(5, 5))
for i in range(traj.positions.shape[1]):
    path = traj.positions[:, i]
    if traj.kinds[i] == LEADER:
        ax.plot(path[:, 0], path[:, 1], lw=0.8, color="tab:red")
        ax.plot(*path[0], "o", ms=3, color="tab:red")
    elif traj.kinds[i] == PLACODE:
        ax.add_patch(plt.Circle(path[0], 0.25, color="tab:green"))
ax.set(
    xlim=(0, traj.box),
    ylim=(0, traj.box),
    aspect="equal",
    title="leaders_coa: ten leaders to the central placode",
)
plt.show()

# %%
# Open it in ASE and OVITO
# ------------------------
# The ``.extxyz`` beside each ``.npz`` is multi-frame extended XYZ: positions (z = 0),
# velocities, radius, kind, id and state per particle, placodes included. Leaders are written
# as carbon, followers as nitrogen and placodes as oxygen (the symbols carry no chemistry;
# readers need element names). ASE reads every frame:
import ase.io

frames = ase.io.read(coa / "trajectories" / "episode_0000.extxyz", index=":")
first = frames[0]
print(len(frames), "frames;", first.get_chemical_formula(), "; columns:", sorted(first.arrays))

# %%
# In OVITO's desktop application, *File > Load File* on the ``.extxyz`` shows the particles with
# their radius; colour them by ``kind`` or ``state`` with *Color coding*. The same from OVITO's
# Python module (``pip install ovito``), if it is installed:
import importlib.util

if importlib.util.find_spec("ovito") is not None:
    from ovito.io import import_file

    pipeline = import_file(str(coa / "trajectories" / "episode_0000.extxyz"))
    data = pipeline.compute(0)
    print("OVITO:", pipeline.source.num_frames, "frames,", data.particles.count, "particles")
else:
    print("OVITO's Python module is not installed; the file opens in OVITO's application")
