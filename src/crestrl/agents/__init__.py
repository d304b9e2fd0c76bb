"""DDPG learner for the cells' force directions (paper section 2.3, Fig. 3).

This package file imports nothing heavy: torch is imported only when a name below that needs it
is first used.

- :class:`DDPGConfig` -- hyper-parameters (defined with the rest of the schema in
  :mod:`crestrl.config`, no torch);
- :class:`DDPG`, :func:`discount_for` -- ``crestrl.agents.ddpg``;
- :class:`Actor`, :class:`Critic`, :func:`mlp` -- ``crestrl.agents.networks``;
- :class:`OUNoise`, :class:`GaussianAngleNoise`, :class:`LinearSchedule` --
  ``crestrl.agents.noise`` (NumPy only);
- :class:`ReplayBuffer`, :class:`ReplaySample` -- ``crestrl.agents.replay``;
- :class:`LearnerState`, :class:`Backend`, :class:`Batch` -- ``crestrl.agents.backends``: the
  learner's networks, targets and optimisers as one value, and the interface of the backends
  that compute on it, side by side there: :class:`TorchBackend` (the reference, with
  :func:`td_target` and :func:`soft_update`) and :class:`NumbaBackend`, chosen by
  ``DDPGConfig.backend``.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from crestrl.agents.backends import Backend, Batch, LearnerState, NumbaBackend, TorchBackend
    from crestrl.agents.backends.torch_backend import soft_update, td_target
    from crestrl.agents.ddpg import DDPG, discount_for
    from crestrl.agents.networks import Actor, Critic, mlp
    from crestrl.agents.noise import GaussianAngleNoise, LinearSchedule, OUNoise
    from crestrl.agents.replay import ReplayBuffer, ReplaySample
    from crestrl.config import DDPGConfig

_WHERE = {
    "Backend": "backends",
    "Batch": "backends",
    "LearnerState": "backends",
    "NumbaBackend": "backends",
    "TorchBackend": "backends",
    "soft_update": "backends.torch_backend",
    "td_target": "backends.torch_backend",
    "DDPG": "ddpg",
    "discount_for": "ddpg",
    "Actor": "networks",
    "Critic": "networks",
    "mlp": "networks",
    "GaussianAngleNoise": "noise",
    "LinearSchedule": "noise",
    "OUNoise": "noise",
    "ReplayBuffer": "replay",
    "ReplaySample": "replay",
}

__all__ = [
    "DDPG",
    "Actor",
    "Backend",
    "Batch",
    "Critic",
    "DDPGConfig",
    "GaussianAngleNoise",
    "LearnerState",
    "LinearSchedule",
    "NumbaBackend",
    "OUNoise",
    "ReplayBuffer",
    "ReplaySample",
    "TorchBackend",
    "discount_for",
    "mlp",
    "soft_update",
    "td_target",
]


def __getattr__(name: str) -> Any:
    if name == "DDPGConfig":
        from crestrl.config import DDPGConfig

        return DDPGConfig
    module = _WHERE.get(name)
    if module is None:
        raise AttributeError(f"module 'crestrl.agents' has no attribute {name!r}")
    value = getattr(importlib.import_module(f"crestrl.agents.{module}"), name)
    globals()[name] = value  # later look-ups skip __getattr__
    return value


def __dir__() -> list[str]:
    return sorted([*globals(), *_WHERE])
