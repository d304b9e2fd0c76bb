"""
Write your own scenario
=======================

A scenario is one TOML file with a table per config section. Every key is optional and falls
back to its documented default (every key, its default and its meaning are on each
:doc:`scenario page </generated/scenarios/index>`). Loading validates the whole file: an
unknown key, a value of the wrong type or out of range, overlapping explicit starts or an
unstable diffusion setting is refused in one line that names the key and what is allowed.
"""

# %%
# Three leaders start in the lower left corner and look for two placodes on the right; no C3a.
import os
import shlex
from pathlib import Path

import matplotlib.pyplot as plt

from crestrl.cli import main


def crestrl(command: str) -> int:
    """Run ``crestrl COMMAND`` in this process, as typed in a shell; returns its exit code."""
    return main(shlex.split(command))


FAST = os.environ.get("CRESTRL_TUTORIAL_FAST") == "1"
OUT = Path(os.environ.get("CRESTRL_TUTORIAL_OUT", "runs/tutorials")) / "scenario"
OUT.mkdir(parents=True, exist_ok=True)

toml = OUT / "two_placodes.toml"
toml.write_text("""
seed = 3

[scenario]
name = "two_placodes"
description = "Three leaders from the lower left corner to two placodes on the right."

[leaders]
count = 3

[placodes]
layout = "explicit"
positions = [[8.5, 2.5], [8.5, 7.5]]

[start]
layout = "region"
region = [0.5, 3.0, 0.5, 3.0]

[arrival]
rule = "remove"

[episode]
max_steps = 3000
""")

# %%
# Check it: ``crestrl scenarios --show FILE`` prints the resolved config, every default filled
# in, exactly what a run records as its ``config.toml``.
import contextlib
import io

from crestrl.config import load_config

cfg = load_config(toml)
print(
    cfg.scenario.description,
    "|",
    cfg.n_cells,
    "cells,",
    len(cfg.placode_positions()),
    "placodes, start",
    cfg.start.layout,
    list(cfg.start.region),
)
shown = io.StringIO()
with contextlib.redirect_stdout(shown):
    assert crestrl(f"scenarios --show {toml}") == 0
print("\n".join(shown.getvalue().splitlines()[:12]), "\n...")

# %%
# A mistake is refused before anything runs, with exit code 2 and one line (here a particle
# step too large for the explicit contact integration):
code = crestrl(f"simulate {toml} --set physics.dt=0.3 --out {OUT / 'bad'}")
print("exit code", code)
assert code == 2 and not (OUT / "bad").exists()

# %%
# Run it and draw the paths over the Sdf1 field the two placodes hold.
from crestrl.io.trajectory import load_npz

run = OUT / "run"
episodes = 10 if FAST else 200
code = crestrl(
    f"simulate {toml} --episodes {episodes} --save-trajectories 1 --out {run} --force --quiet"
)
assert code == 0
traj = load_npz(run / "trajectories" / "episode_0000.npz")
n = cfg.n_cells
fig, ax = plt.subplots(figsize=(5, 5))
assert traj.sdf1 is not None
ax.imshow(traj.sdf1, origin="lower", extent=(0, traj.box, 0, traj.box), cmap="magma")
for i in range(n):
    ax.plot(traj.positions[:, i, 0], traj.positions[:, i, 1], color="white", lw=1)
for x, y in cfg.placode_positions():
    ax.add_patch(plt.Circle((x, y), cfg.placodes.diameter / 2, color="tab:green"))
ax.set(title="two_placodes: paths over Sdf1", aspect="equal")
plt.show()

# %%
# Use the file wherever a scenario name is accepted: ``crestrl simulate FILE``,
# ``crestrl train FILE``, ``gymnasium.make("crestrl/SingleLeader-v0", config=FILE)`` (one
# cell) or ``crestrl.envs.parallel_env(FILE)``. To start from a bundled scenario instead,
# ``crestrl scenarios --show leaders_coa > mine.toml`` writes it out in full.
from crestrl.envs import parallel_env

env = parallel_env(toml)
obs, infos = env.reset(seed=0)
print(env.possible_agents, {a: o.shape for a, o in obs.items()})
