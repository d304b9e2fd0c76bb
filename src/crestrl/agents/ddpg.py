"""Deep deterministic policy gradient learner (paper section 2.3, algorithm of Fig. 3).

One :class:`DDPG` holds an actor mu(s), a critic Q(s, a), their target copies mu' and Q', two
Adam optimisers, a replay memory and one exploration-noise process per environment slot. It does
not know the environment: a training loop calls

    raw, directions = agent.act(obs, explore=True)      # directions (B, 2) drive the cells
    agent.store(obs, raw, reward, next_obs, discount)   # discount from discount_for(...)
    logs = agent.train_step()                           # updates_per_step updates, or {}

and evaluation calls :meth:`DDPG.policy_directions`. All randomness (initial weights, noise,
minibatches) comes from the ``seed`` given to the constructor, through private generators: the
global NumPy and torch random states are neither read nor advanced.

``config.backend`` picks who computes (:mod:`crestrl.agents.backends`): "torch"
(``TorchBackend``, the reference) or "numba" (``NumbaBackend``, the same update and actor in
compiled code). Both work on one ``LearnerState`` (networks, targets, Adam), so a checkpoint of
either loads into the other. Actions become directions by the rules of :mod:`crestrl.actions`,
inside the backends.
"""

from __future__ import annotations

import copy
import dataclasses
import math
import os
import pickle
import warnings
from pathlib import Path
from typing import Any

import numpy as np
import torch
from numpy.typing import ArrayLike, NDArray

from crestrl.agents.backends import make_backend
from crestrl.agents.backends.protocol import LOG_KEYS, STATE_KEYS, Batch, LearnerState, Logs
from crestrl.agents.networks import Actor, Critic
from crestrl.agents.noise import GaussianAngleNoise, LinearSchedule, OUNoise
from crestrl.agents.replay import ReplayBuffer, ReplaySample
from crestrl.config import (
    MAX_HIDDEN_WIDTH,
    MAX_NETWORK_PARAMETERS,
    DDPGConfig,
    check_bytes,
    check_network_shape,
)
from crestrl.errors import ConfigError, shown
from crestrl.io import atomic

__all__ = ["DDPG", "discount_for", "with_time_left"]

_FORMAT = 1  # version of the state_dict layout
#: Most noise slots a checkpoint may ask for: train.n_worlds times the cells of two types.
_MAX_NOISE_SLOTS = 4096 * 2 * 5000

Noise = OUNoise | GaussianAngleNoise


# ----------------------------------------------------------------------------- pure functions


def discount_for(gamma: float, steps: ArrayLike, terminated: ArrayLike) -> NDArray[np.float32]:
    """Bootstrap factor of transitions: gamma^steps where not terminated, 0 where terminated.

    ``steps`` (>= 1) is how many env steps the decision was held (1 without action repeat);
    ``terminated`` is true when the episode ended by reaching its goal during those steps, not
    by the step cap (truncation keeps gamma^steps). Broadcasts; returns float32 of that shape.
    """
    if not 0.0 <= gamma <= 1.0:
        raise ValueError(f"gamma = {gamma} must lie in [0, 1]")
    k = np.asarray(steps)
    if np.any(k < 1):
        raise ValueError("steps must be >= 1")
    done = np.asarray(terminated, dtype=bool)
    return np.where(done, 0.0, np.power(float(gamma), k)).astype(np.float32)


# ----------------------------------------------------------------------------- helpers


def with_time_left(obs: ArrayLike, time_left: ArrayLike) -> NDArray[np.float32]:
    """The critic's state of a ``time_input`` learner: ``obs`` (..., D) with the time left of
    the training episode (...,) appended as its last column."""
    o = np.asarray(obs, dtype=np.float32)
    t = np.asarray(time_left, dtype=np.float32)[..., None]
    return np.concatenate((o, np.broadcast_to(t, (*o.shape[:-1], 1))), axis=-1)


def _to_torch_tree(obj: Any) -> Any:
    """NumPy arrays -> tensors, recursively, so a checkpoint loads with weights_only=True."""
    if isinstance(obj, np.ndarray):
        return torch.from_numpy(np.ascontiguousarray(obj))
    if isinstance(obj, dict):
        return {k: _to_torch_tree(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return type(obj)(_to_torch_tree(v) for v in obj)
    return obj


def _mean_logs(logs: list[Logs]) -> Logs:
    return {k: sum(d[k] for d in logs) / len(logs) for k in LOG_KEYS}


def _numpy32(t: torch.Tensor | NDArray[Any]) -> NDArray[np.float32]:
    """A C-contiguous float32 array of a minibatch field (tensor or array), no copy if it is."""
    arr = t.detach().numpy() if isinstance(t, torch.Tensor) else t
    return np.ascontiguousarray(arr, dtype=np.float32)


# ----------------------------------------------------------------------------- the learner


class DDPG:
    """DDPG agent for ``obs_dim``-dimensional states (paper Fig. 3), see the module docstring.

    Attributes used by training loops: ``backend`` (its ``state`` holds ``actor``, ``critic``,
    ``actor_target``, ``critic_target`` and their optimisers, also readable on the agent),
    ``replay`` (a :class:`ReplayBuffer` of ``config.memory_size``), ``updates`` (gradient
    updates done) and ``env_steps`` (exploring :meth:`act` calls so far; it drives the noise
    decay, and a loop that counts env steps differently, e.g. with action repeat, may assign it).
    """

    def __init__(self, obs_dim: int, config: DDPGConfig, seed: int) -> None:
        if obs_dim < 1:
            raise ValueError(f"obs_dim = {obs_dim} must be >= 1")
        self.obs_dim = int(obs_dim)
        self.config = config
        self.seed = int(seed)
        if config.torch_threads > 0:
            # Process-wide; small MLPs on many threads are slower and fight the simulator.
            torch.set_num_threads(config.torch_threads)

        # One child stream per consumer, so e.g. more noise draws never shift the minibatches.
        init_seq, replay_seq, noise_seq = np.random.SeedSequence(self.seed).spawn(3)
        gen = torch.Generator().manual_seed(int(init_seq.generate_state(1, np.uint64)[0]))
        self.backend = make_backend(LearnerState.build(obs_dim, config, gen), config)

        self.replay = ReplayBuffer(
            config.memory_size,
            self.critic_obs_dim,
            self.critic_dim,
            np.random.default_rng(replay_seq),
        )
        self._noise_rng = np.random.default_rng(noise_seq)
        self._noise: Noise | None = None  # built at the first exploring act(), one row per slot
        self._schedule = LinearSchedule(config.sigma, config.sigma_final, config.sigma_decay_steps)
        self.updates = 0
        self.env_steps = 0

    # -- the state's parts, for loops and tests that look at the networks

    @property
    def actor(self) -> Actor:
        """The online actor network."""
        return self.backend.state.actor

    @property
    def critic(self) -> Critic:
        """The online critic network."""
        return self.backend.state.critic

    @property
    def actor_target(self) -> Actor:
        """The target actor (a Polyak average of the actor)."""
        return self.backend.state.actor_target

    @property
    def critic_target(self) -> Critic:
        """The target critic (a Polyak average of the critic)."""
        return self.backend.state.critic_target

    @property
    def actor_opt(self) -> torch.optim.Adam:
        """The actor's Adam optimiser."""
        return self.backend.state.actor_opt

    @property
    def critic_opt(self) -> torch.optim.Adam:
        """The critic's Adam optimiser."""
        return self.backend.state.critic_opt

    # -- shapes

    @property
    def raw_dim(self) -> int:
        """Width of the actor's raw output: 1 for "angle", 2 for "direction"."""
        return self.actor.raw_dim

    @property
    def critic_obs_dim(self) -> int:
        """Width of the critic's state, and of the stored obs: ``obs_dim``, plus the time left
        with ``time_input``."""
        return self.obs_dim + int(self.config.time_input)

    @property
    def critic_dim(self) -> int:
        """Width of the critic-input action stored in the replay memory."""
        return self.actor.critic_dim

    # -- acting

    def _obs_array(self, obs: ArrayLike) -> NDArray[np.float32]:
        arr = np.asarray(obs, dtype=np.float32)
        if arr.ndim != 2 or arr.shape[1] != self.obs_dim:
            raise ValueError(f"obs has shape {arr.shape}; expected (B, {self.obs_dim})")
        return arr

    def _make_noise(self, n_slots: int) -> Noise:
        c = self.config
        if c.noise == "ou":
            return OUNoise((n_slots, 1), c.ou_theta, c.ou_sigma, c.ou_dt, self._noise_rng)
        return GaussianAngleNoise(c.angle_sigma, self._noise_rng, (n_slots, 1))

    def noise_scale(self) -> float:
        """Current multiplier of the noise sigma from the linear decay (1 without decay)."""
        base = self.config.sigma
        return self._schedule(self.env_steps) / base if base > 0 else 1.0

    def reset_noise(self, slots: ArrayLike | None = None, n_slots: int | None = None) -> None:
        """Restart the exploration noise of environment slots ``slots`` (all for None).

        Call it when the episode of a slot restarts (OU noise is a process in time; the
        Gaussian noise has nothing to reset). ``n_slots`` rebuilds the noise for that many
        slots, all at rest, e.g. when the number of rows given to :meth:`act` changes.
        """
        if n_slots is not None:
            self._noise = self._make_noise(n_slots)
        elif self._noise is not None:
            self._noise.reset(slots)

    def act(
        self, obs: ArrayLike, explore: bool, noise_state: Noise | None = None
    ) -> tuple[NDArray[np.float32], NDArray[np.float64]]:
        """Actions for B slots: (raw (B, raw_dim) float32, unit directions (B, 2) float64).

        Row b of ``obs`` (B, obs_dim) is environment slot b. With ``explore`` the actor's output
        is perturbed by the slot's noise: angle + OU adds the OU value to a and clips to
        [-1, 1] (as in the paper); angle + gaussian_angle turns psi by the drawn angle (a wraps
        around [-1, 1)); direction rotates u by the drawn angle (pi times the OU value for OU
        noise). The returned raw action is the perturbed one: pass it to :meth:`store`.
        ``noise_state`` is an optional noise object of shape (B, 1) used instead of the agent's
        own per-slot noise (its scale is then left to its owner); each exploring call without
        it advances ``env_steps`` by one.
        """
        raw = self.backend.raw_actions(self._obs_array(obs), False)
        if explore:
            noise = noise_state
            if noise is None:
                if self._noise is None:
                    self._noise = self._make_noise(raw.shape[0])
                elif self._noise.shape[0] != raw.shape[0]:
                    raise ValueError(
                        f"act got {raw.shape[0]} rows but the noise has "
                        f"{self._noise.shape[0]} slots; call reset_noise(n_slots=...)"
                    )
                noise = self._noise
                noise.scale = self.noise_scale()
                self.env_steps += 1
            draw = noise.sample().reshape(raw.shape[0])
            if self.config.action == "angle":
                if self.config.noise == "ou":
                    raw[:, 0] = np.clip(raw[:, 0] + draw, -1.0, 1.0)
                else:
                    raw[:, 0] = np.mod(raw[:, 0] + draw / math.pi + 1.0, 2.0) - 1.0
            else:
                angle = math.pi * draw if self.config.noise == "ou" else draw
                raw = self.backend.rotate(raw, angle)
        return raw, self.backend.directions(raw)

    def policy_directions(self, obs: ArrayLike, target: bool = False) -> NDArray[np.float64]:
        """Deterministic unit force directions (B, 2) of mu(s) for obs (B, obs_dim).

        ``target`` uses the target actor, a Polyak average of the actor (eq. 14) that does not
        swing from one update to the next.
        """
        return self.backend.directions(self.backend.raw_actions(self._obs_array(obs), target))

    def critic_input(self, raw: ArrayLike) -> NDArray[np.float32]:
        """Critic-input actions (B, critic_dim) for raw actions (B, raw_dim): what is stored."""
        arr = np.asarray(raw, dtype=np.float32).reshape(-1, self.raw_dim)
        return self.backend.critic_input(arr)

    def discount(self, steps: ArrayLike, terminated: ArrayLike) -> NDArray[np.float32]:
        """:func:`discount_for` with this agent's gamma."""
        return discount_for(self.config.gamma, steps, terminated)

    # -- learning

    def store(
        self,
        obs: ArrayLike,
        raw: ArrayLike,
        reward: ArrayLike,
        next_obs: ArrayLike,
        discount: ArrayLike,
    ) -> None:
        """Add B transitions to the replay memory; rewards are multiplied by reward_scale.

        ``obs`` and ``next_obs`` are the critic's states (B, critic_obs_dim): with
        ``time_input`` each ends in the time left (:func:`with_time_left`)."""
        r = np.asarray(reward, dtype=np.float32) * np.float32(self.config.reward_scale)
        self.replay.add(obs, self.critic_input(raw), r, next_obs, discount)

    @property
    def ready(self) -> bool:
        """Whether the memory holds enough transitions for :meth:`train_step` to update."""
        need = max(self.config.learning_starts, self.config.batch_size)
        return len(self.replay) >= need

    def train_step(self) -> Logs:
        """``updates_per_step`` updates on fresh minibatches; mean logs, or {} if not ready."""
        if not self.ready or self.config.updates_per_step == 0:
            return {}
        rb, n = self.replay, self.config.batch_size
        # Rows of the ring, drawn as ReplayBuffer.sample draws them; the backend gathers them.
        logs = [
            self.backend.update(
                Batch(rb.obs, rb.act, rb.reward, rb.next_obs, rb.discount, rb.sample_indices(n))
            )
            for _ in range(self.config.updates_per_step)
        ]
        self.updates += len(logs)
        return _mean_logs(logs)

    def update(self, sample: ReplaySample) -> Logs:
        """One DDPG update (:meth:`~crestrl.agents.backends.TorchBackend.update`) on B transitions.

        Returns losses/critic, losses/actor, values/q_mean (mean Q(s, a) before the step) and
        values/target_mean (mean y).
        """
        o, a, r, o2, d = (_numpy32(t) for t in sample)
        logs = self.backend.update(Batch(o, a, r, o2, d, np.arange(len(o), dtype=np.int64)))
        self.updates += 1
        return logs

    def set_learning_rates(self, actor_lr: float, critic_lr: float) -> None:
        """Change both Adam learning rates (e.g. for a fine-tuning phase); keeps their moments."""
        self.backend.state.set_learning_rates(actor_lr, critic_lr)

    # -- state

    def state_dict(self, include_replay: bool = True) -> dict[str, Any]:
        """Everything needed to resume exactly: networks, targets, optimisers, noise, counters.

        The tensors are copies (an optimiser's load_state_dict would otherwise share them with
        this agent). ``include_replay=False`` leaves out the replay memory (small checkpoints
        for evaluation).
        """
        state: dict[str, Any] = {
            "format": _FORMAT,
            "obs_dim": self.obs_dim,
            "seed": self.seed,
            "config": dataclasses.asdict(self.config),
            **self.backend.state_dict(),  # networks, targets, optimisers: STATE_KEYS
            "noise_rng": self._noise_rng.bit_generator.state,
            "noise": None,
            "updates": self.updates,
            "env_steps": self.env_steps,
        }
        if self._noise is not None:
            state["noise"] = {"n_slots": self._noise.shape[0], **self._noise.state_dict()}
        state = copy.deepcopy(state)
        state["replay"] = self.replay.state_dict() if include_replay else None
        return state

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore :meth:`state_dict` output into this agent.

        The network shapes (obs_dim, action, hidden) must match. Other settings come from this
        agent's config, including the learning rates, which replace the saved ones. The replay
        memory is restored when the state holds one.
        """
        if state.get("format") != _FORMAT:
            raise ValueError(f"unknown DDPG state format {state.get('format')!r}")
        saved = state["config"]
        mine = (self.obs_dim, self.config.action, tuple(self.config.hidden))
        theirs = (int(state["obs_dim"]), saved["action"], tuple(saved["hidden"]))
        if mine != theirs:
            raise ValueError(
                f"checkpoint networks (obs_dim, action, hidden) = {theirs} do not match this "
                f"agent's {mine}"
            )
        self.backend.load_state_dict({k: state[k] for k in STATE_KEYS})
        self.set_learning_rates(self.config.actor_lr, self.config.critic_lr)
        self._noise_rng.bit_generator.state = state["noise_rng"]
        noise = state["noise"]
        if noise is None:
            self._noise = None
        else:
            self._noise = self._make_noise(int(noise["n_slots"]))
            self._noise.load_state_dict(noise)
            # The noise object shares the agent's generator; its saved state is the same one.
            self._noise_rng.bit_generator.state = state["noise_rng"]
        if state.get("replay") is not None:
            self.replay.load_state_dict(state["replay"])
        self.updates = int(state["updates"])
        self.env_steps = int(state["env_steps"])

    def save(self, path: str | os.PathLike[str], include_replay: bool = True) -> None:
        """Write :meth:`state_dict` atomically (:func:`crestrl.io.atomic.write_stream`)."""
        target = Path(path)
        target.parent.mkdir(parents=True, exist_ok=True)
        state = _to_torch_tree(self.state_dict(include_replay=include_replay))
        atomic.write_stream(target, lambda fh: torch.save(state, fh))

    def load(self, path: str | os.PathLike[str]) -> None:
        """Restore a checkpoint written by :meth:`save` (loaded with weights_only=True)."""
        self.load_state_dict(_read_checkpoint(path))

    @classmethod
    def from_checkpoint(cls, path: str | os.PathLike[str]) -> DDPG:
        """A new agent built from the config, obs_dim and seed saved in ``path``, then loaded.

        The shapes the file asks for are checked against the limits of
        :class:`DDPGConfig` before anything is built (:func:`check_saved_shapes`).
        """
        state = _read_checkpoint(path)
        saved = dict(state["config"])
        saved["hidden"] = tuple(saved["hidden"])
        config = DDPGConfig(**saved)  # its own limits: hidden, memory_size...
        obs_dim = state["obs_dim"]
        check_saved_shapes(obs_dim, config, [state.get(k) for k in STATE_KEYS[:4]])
        noise = state.get("noise")
        if isinstance(noise, dict) and not 1 <= int(noise.get("n_slots", 1)) <= _MAX_NOISE_SLOTS:
            raise ConfigError(f"noise n_slots = {noise['n_slots']} is out of range")
        check_bytes(
            f"the learner of {os.fspath(path)}",
            {"replay memory": config.memory_size * (2 * obs_dim + 4) * 4},
        )
        agent = cls(obs_dim, config, int(state["seed"]))
        agent.load_state_dict(state)
        return agent


def check_saved_shapes(obs_dim: Any, config: DDPGConfig, nets: list[Any]) -> None:
    """Refuse (ConfigError) a saved learner whose shapes exceed the limits, before any network
    is built: ``obs_dim`` and ``config.hidden`` as :func:`check_network_shape` allows, and every
    tensor of the saved state dicts ``nets`` (None entries skipped) at most
    MAX_HIDDEN_WIDTH wide a side and MAX_NETWORK_PARAMETERS in all."""
    check_network_shape(obs_dim, config.hidden)
    for net in nets:
        if net is None:
            continue
        if not isinstance(net, dict):
            raise ConfigError("a saved network is not a table of tensors")
        for name, t in net.items():
            shape = tuple(getattr(t, "shape", ()))
            if any(d > MAX_HIDDEN_WIDTH for d in shape) or math.prod(shape) > (
                MAX_NETWORK_PARAMETERS
            ):
                raise ConfigError(
                    f"saved tensor {shown(str(name), bare=True)} has shape {list(shape)}; at "
                    f"most {MAX_HIDDEN_WIDTH} a side (limits before work)"
                )


def _read_checkpoint(path: str | os.PathLike[str]) -> dict[str, Any]:
    try:
        with warnings.catch_warnings():  # torch warns about pickle protocols on stderr
            warnings.simplefilter("ignore")
            state = torch.load(path, map_location="cpu", weights_only=True)
    except pickle.UnpicklingError:
        # torch's own message suggests weights_only=False, which would run the file's code.
        raise ValueError(
            "it holds pickled Python objects besides tensors and plain data, which crestrl "
            "never loads"
        ) from None
    if not isinstance(state, dict):
        raise ValueError(f"{os.fspath(path)!r} is not a DDPG checkpoint")
    return state
