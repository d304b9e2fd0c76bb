"""``crestrl bench``: performance measured side by side, written as ``bench.json`` and ``bench.md``.

One module per section (each can be selected on its own with ``--only``), each with its
``run``, its summary keys and its ``SECTION``; :mod:`crestrl.bench.registry` lists them in the
order they run:

* :mod:`~crestrl.bench.diffusion`: the C3a step, NumPy reference against the compiled kernel,
  single and batched;
* :mod:`~crestrl.bench.envs`: env steps per second, single env against BatchEnv, with the
  numba threading layers (:mod:`~crestrl.bench.layers`, one process per sample by
  :mod:`~crestrl.bench.layer_probe`);
* :mod:`~crestrl.bench.train`: training steps per second against Stable-Baselines3 DDPG;
* :mod:`~crestrl.bench.scaling`: world-step cost against the cell count, C3a cost against the
  grid size;
* :mod:`~crestrl.bench.video`: the video renderer against the matplotlib one;
* :mod:`~crestrl.bench.collective`: 3.2 and 3.3 training on the paper's C3a fields against the
  cheap schemes, with both cores (:mod:`~crestrl.bench.cores`).

:mod:`~crestrl.bench.timing` holds the helpers every section times with,
:mod:`~crestrl.bench.settings` the sample counts of each level, :mod:`~crestrl.bench.run` the
run itself and :mod:`~crestrl.bench.markdown` ``bench.md``.

Every row is the median, minimum and maximum over repeated samples. Every comparison is a
ratio taken pair by pair from samples measured in alternation (A B A B ...), so that the
drifts of a shared machine hit both sides; its median, minimum and maximum are reported. The
test suite holds no timed tests: performance claims come from here.
"""

from __future__ import annotations

from crestrl.bench.markdown import render_markdown
from crestrl.bench.registry import SECTIONS
from crestrl.bench.run import run_bench, write_bench
from crestrl.bench.settings import LEVELS, BenchSettings
from crestrl.bench.train import TRAIN_SETTINGS

__all__ = [
    "LEVELS",
    "SECTIONS",
    "TRAIN_SETTINGS",
    "BenchSettings",
    "render_markdown",
    "run_bench",
    "write_bench",
]
