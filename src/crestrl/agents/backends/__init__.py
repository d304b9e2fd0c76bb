"""The two learner backends side by side, and the interface they share.

- :mod:`~crestrl.agents.backends.protocol`: :class:`LearnerState` (networks, targets, Adam as
  one value), :class:`Batch` and the :class:`Backend` protocol;
- :mod:`~crestrl.agents.backends.torch_backend`: :class:`TorchBackend`, the readable reference
  (torch modules and autograd);
- :mod:`~crestrl.agents.backends.numba_backend`: :class:`NumbaBackend`, the same arithmetic in
  one compiled call per update.

``DDPGConfig.backend`` picks one (:func:`make_backend`); both work on one
:class:`LearnerState`, so a checkpoint of either loads into the other.
"""

from __future__ import annotations

from crestrl.agents.backends.numba_backend import NumbaBackend
from crestrl.agents.backends.protocol import Backend, Batch, LearnerState, Logs
from crestrl.agents.backends.torch_backend import TorchBackend
from crestrl.config import DDPGConfig

__all__ = [
    "Backend",
    "Batch",
    "LearnerState",
    "Logs",
    "NumbaBackend",
    "TorchBackend",
    "make_backend",
]


def make_backend(state: LearnerState, config: DDPGConfig) -> Backend:
    """The backend ``config.backend`` names, working on ``state``."""
    if config.backend == "numba":
        return NumbaBackend(state, config)
    return TorchBackend(state, config)
