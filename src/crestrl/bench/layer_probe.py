"""One sample of the threading-layer comparison, run by ``crestrl bench`` in a fresh process:
``python -m crestrl.bench.layer_probe STEPS CALLS WORLDS``.

A fresh process per sample, because numba fixes its threading layer at the first parallel
kernel (the parent sets ``NUMBA_THREADING_LAYER``). Prints one JSON line: the layer, seconds
per BatchEnv step and per batched C3a step for each thread count, and whether a child forked
after those kernels ran exited cleanly.
"""

from __future__ import annotations

import json
import os
import sys
import time
from collections.abc import Sequence
from typing import Any

__all__ = ["main"]


def main(argv: Sequence[str]) -> None:
    """Time ``STEPS`` BatchEnv steps and ``CALLS`` batched C3a steps over ``WORLDS`` worlds."""
    import numba
    import numpy as np

    from crestrl.bench.diffusion import C3A_SUBSTEPS, c3a_case
    from crestrl.envs import BatchEnv
    from crestrl.fields import diffuse_batch

    steps, calls, worlds = (int(x) for x in argv[:3])
    env = BatchEnv("single_leader", worlds, seed=0, keep_finished=False, action="direction")
    env.reset()
    acts = np.random.default_rng(0).normal(size=(steps, worlds, 1, 2))
    _, r, _, field, table = c3a_case(101, worlds=worlds)
    stack = np.repeat(field[None], worlds, axis=0)
    out: dict[str, Any] = {"layer": None, "env": {}, "c3a": {}}
    for t in sorted({1, numba.config.NUMBA_NUM_THREADS}):  # type: ignore[attr-defined]
        numba.set_num_threads(t)
        env.step(acts[0])
        diffuse_batch(stack, table, 1.0, r, 0.0, False, C3A_SUBSTEPS)
        t0 = time.perf_counter()
        for a in acts:
            env.step(a)
        out["env"][t] = (time.perf_counter() - t0) / steps
        t0 = time.perf_counter()
        for _ in range(calls):
            diffuse_batch(stack, table, 1.0, r, 0.0, False, C3A_SUBSTEPS)
        out["c3a"][t] = (time.perf_counter() - t0) / calls
    out["layer"] = numba.threading_layer()
    sys.stdout.flush()
    pid = os.fork()
    if pid == 0:
        env.step(acts[0])
        os._exit(0)
    _, status = os.waitpid(pid, 0)
    out["fork_ok"] = os.WIFEXITED(status) and os.WEXITSTATUS(status) == 0
    print(json.dumps(out))


if __name__ == "__main__":
    main(sys.argv[1:])
