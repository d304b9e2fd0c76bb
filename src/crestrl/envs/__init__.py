"""RL environments over the one simulation world: Gymnasium, Gymnasium vector, PettingZoo, batch.

* :class:`SingleLeaderEnv` -- ``gymnasium.make("crestrl/SingleLeader-v0")`` (paper 3.1);
* :class:`SingleLeaderVectorEnv` -- ``gymnasium.make_vec("crestrl/SingleLeader-v0",
  num_envs=64, vectorization_mode="vector_entry_point")``;
* :func:`parallel_env` -- PettingZoo ``ParallelEnv`` of the multi-cell scenarios (3.2, 3.3);
* :class:`BatchEnv` -- the native batched view used for training and evaluation at scale.

All of them wrap :class:`crestrl.world.World` and share :mod:`crestrl.envs.task` (observation
features, action mapping, rewards). Importing this package only registers the Gymnasium id;
the env modules (numba kernels, PettingZoo, matplotlib for rendering) load on first use.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

import gymnasium

if TYPE_CHECKING:
    from crestrl.envs.batch import BatchEnv, FinishedEpisode
    from crestrl.envs.parallel import CellsParallelEnv, parallel_env
    from crestrl.envs.single import SingleLeaderEnv
    from crestrl.envs.vector import SingleLeaderVectorEnv

__all__ = [
    "SINGLE_LEADER_ID",
    "BatchEnv",
    "CellsParallelEnv",
    "FinishedEpisode",
    "SingleLeaderEnv",
    "SingleLeaderVectorEnv",
    "parallel_env",
]

#: The Gymnasium id of :class:`SingleLeaderEnv` (and of its vector env).
SINGLE_LEADER_ID = "crestrl/SingleLeader-v0"

# No max_episode_steps: the env truncates at episode.max_steps itself, and a TimeLimit wrapper
# on top would truncate a second, differently configured way. No OrderEnforcing either: the env
# refuses step() before reset() itself, and render() before reset() draws the empty box (as
# Gymnasium's benchmark_render asks of a fresh env).
if SINGLE_LEADER_ID not in gymnasium.registry:
    gymnasium.register(
        id=SINGLE_LEADER_ID,
        entry_point="crestrl.envs.single:SingleLeaderEnv",
        vector_entry_point="crestrl.envs.vector:SingleLeaderVectorEnv",
        order_enforce=False,
    )

_LAZY = {
    "BatchEnv": "crestrl.envs.batch",
    "FinishedEpisode": "crestrl.envs.batch",
    "CellsParallelEnv": "crestrl.envs.parallel",
    "parallel_env": "crestrl.envs.parallel",
    "SingleLeaderEnv": "crestrl.envs.single",
    "SingleLeaderVectorEnv": "crestrl.envs.vector",
}


def __getattr__(name: str) -> Any:
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module 'crestrl.envs' has no attribute {name!r}")
    return getattr(importlib.import_module(module), name)
