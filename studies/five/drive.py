"""Train the stages of the five-seed study (`reproduce all --train-seeds 5 --portable`) and
stop before the evaluation, in an order that puts the longest chain first.

    python studies/five/drive.py OUT [KEY_PATTERN,...]

OUT must stay /work/five: each kept stage's config.toml names its parents by absolute path,
and a stage is reused only when its config text is the same. KEY_PATTERNs (fnmatch, e.g.
``seed0/single_leader,*/leaders_coa``) are trained first, in that order (default: ORDER, the
budget study's leaders_coa chain first, the longest). The stages already finished in OUT are
reused; restore the kept ones first with ``python studies/five/keep.py restore``.
"""

from __future__ import annotations

import fnmatch
import os
import sys
from pathlib import Path

from crestrl import numerics

if not numerics.active():  # portable numerics are set before anything imports torch or numba
    env = numerics.switched(True, os.environ)
    os.execve(sys.executable, [sys.executable, *sys.argv], env)

from crestrl.experiments.executors import make_executor
from crestrl.reproduce import run as R

#: The default order: the leaders_coa chain (16 budgets one after another), the leaders_cil
#: chain, the first seed, the 3.1 networks the other seeds start from, the rest.
ORDER = (
    "seed0/single_leader",
    "seed0/leaders_coa",
    *(f"budget{m}x/leaders_coa" for m in (2, 4, 8, 16)),
    "seed0/leaders_cil",
    *(f"budget{m}x/leaders_cil" for m in (2, 4, 8, 16)),
    "seed0/*",
    "seed1/single_leader",
    "seed2/single_leader",
    "seed*/*",
    "budget2x/*",
    "budget4x/*",
    "budget8x/*",
    "*",
)


class TrainedAll(Exception):
    """Raised after the training to skip the evaluation."""


def main() -> None:
    out = Path(sys.argv[1])
    first = [p for p in sys.argv[2].split(",") if p] if len(sys.argv) > 2 else list(ORDER)
    original = R.run_planned

    def rank(st) -> int:
        hits = [i for i, p in enumerate(first) if fnmatch.fnmatch(st.key, p)]
        return hits[0] if hits else len(first)

    def ordered(todo, out_, log, executor=None):
        todo = sorted(todo, key=rank)  # stable: the plan's order within a rank
        for st in todo:
            print(f"planned {st.key} after {list(st.after)}", flush=True)
        original(todo, out_, log, executor)
        raise TrainedAll

    R.run_planned = ordered
    try:
        R.reproduce(
            ["all"],
            out,
            train_seeds=5,
            force=True,
            executor=make_executor("local", jobs=2),
            numerics_portable=True,
        )
    except TrainedAll:
        print("all planned stages trained", flush=True)


if __name__ == "__main__":
    main()
