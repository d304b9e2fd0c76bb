"""The benchmarks live in the package now: ``crestrl bench`` (:mod:`crestrl.bench`).

This wrapper forwards its arguments, e.g. ``python benchmarks/bench.py --quick --out runs/bench``
(see ``crestrl bench --help``). The former bench_diffusion.py, bench_envs.py and bench_train.py
are its ``diffusion``, ``envs`` and ``train`` sections (``--only SECTION``).
"""

import sys

from crestrl.cli import main

if __name__ == "__main__":
    raise SystemExit(main(["bench", *sys.argv[1:]]))
