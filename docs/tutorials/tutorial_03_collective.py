"""
The collective cases and what the report's claims mean
======================================================

Paper 3.2 compares ten leaders with contact inhibition of locomotion only
(:term:`CIL`, scenario ``leaders_cil``) and with :term:`C3a` co-attraction as well
(:term:`CoA`, ``leaders_coa``); paper 3.3 adds :term:`followers <follower>` that sense only
C3a (``leaders_followers``). ``crestrl reproduce`` turns every claim of
the paper into a test on per-episode rows and reports whether it holds
(:doc:`/results/report`). This tutorial computes the 3.2 claims for the agent-based model from
a handful of paired episodes, with the same functions the report uses
(:mod:`crestrl.reproduce.cases` for the rows, :mod:`crestrl.reproduce.claims` for the tests).
"""

# %%
# :term:`Paired episodes <paired episodes>`: episode k of a seed starts from the same
# configuration in every scenario that has the same cells, so CIL and CoA are compared start by
# start.
import os

import matplotlib.pyplot as plt
import numpy as np

from crestrl.config import load_config
from crestrl.reproduce import cases, claims

FAST = os.environ.get("CRESTRL_TUTORIAL_FAST") == "1"
EPISODES = 8 if FAST else 50  # claims.MIN_SAMPLES = 7 decide a claim; the report uses 50
MAX_STEPS = 1500  # the report's cap for 3.2

rows = {}
for case in ("leaders_cil", "leaders_coa"):
    cfg = load_config(case, [f"episode.max_steps={MAX_STEPS}"])
    spec = cases.CaseSpec(cases.rule_factory, EPISODES, seed=2024)
    res = cases.run_cases(cfg, [spec], case, progress=False)[0]
    rows[case] = cases.episode_rows(res, cfg, case=case)
print(sorted(rows["leaders_coa"][0]))

# %%
# Each row holds one episode's collective metrics (:func:`crestrl.metrics.summarize`):
# ``steps_to_90pct`` is the step at which 90 % of the cells had arrived (NaN when never),
# ``nearest_neighbour_distance`` the mean distance of a cell to its nearest neighbour over
# steps 50-150 (smaller: more clustered), ``clusters`` the number of groups in contact, and so on.
cil, coa = rows["leaders_cil"], rows["leaders_coa"]
fig, axes = plt.subplots(1, 2, figsize=(10, 4))
for ax, key, label in (
    (axes[0], "steps_to_90pct", "steps until 90 % arrived"),
    (axes[1], "nearest_neighbour_distance", "nearest-neighbour distance"),
):
    a = np.array([r[key] for r in cil], dtype=float)
    b = np.array([r[key] for r in coa], dtype=float)
    ax.plot(a, b, "o")
    lo, hi = np.nanmin([a, b]), np.nanmax([a, b])
    ax.plot([lo, hi], [lo, hi], "k--", lw=0.8)
    ax.set(xlabel=f"CIL: {label}", ylabel=f"CoA: {label}", title="one point per paired start")
fig.tight_layout()
plt.show()

# %%
# The claims
# ----------
# Each claim is a pure function of rows returning a :class:`~crestrl.reproduce.claims.Verdict`:
# ``holds`` (True, False, or None when there are fewer than ``MIN_SAMPLES`` pairs), the test
# that decided it and the numbers behind it. The tests are one-sided paired Wilcoxon tests at
# p < 0.01 with a minimum effect (CoA at least 2 % slower, at least 8 % closer), so a claim
# holds only when the data show the effect the paper describes, and clearly.
verdicts = [
    claims.slower_with_coa(cil, coa, MAX_STEPS),
    claims.cluster_with_coa(cil, coa),
    claims.arrive_32(cil, coa, within=MAX_STEPS),
]
for v in verdicts:
    section, statement = claims.STATEMENTS[v.claim]
    print(
        f"[{section}] {statement}\n    test: {v.test}\n    ours: {v.summary}\n"
        f"    holds: {v.holds}\n"
    )

# %%
# What the report says
# --------------------
# :doc:`/results/report` lists every claim for the learned policies and for the agent-based
# model on the same starts. Read each row as: *the paper says* (claim), *we test it so* (test),
# *we measured* (ours), *the test passes* (holds). A claim that fails is reported as failing:
# for instance the agent-based model with the paper's follower rule does not bring every
# follower to the placodes in 3.3 (docs/model/measured.md 2.16), while with the declared option
# ``c3a.follower_sources = "leaders"`` it does. The same run wrote Fig. 5 and 6:
#
# .. image:: /results/fig5/fig5_metrics.png
#    :width: 90%
#
# ``crestrl reproduce fig5 fig6 --rule-only --out DIR`` computes the agent-based half of these
# claims without training; ``crestrl reproduce all --out DIR`` trains every stage first.
