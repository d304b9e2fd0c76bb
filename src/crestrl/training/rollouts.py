"""One training run with its transitions collected by N Ray actors (``--rollout-workers N``).

Each :class:`RolloutWorker` is a Ray actor holding a
:class:`~crestrl.training.collector.Collector` (a batched world of ``train.n_worlds`` boxes and
a copy of the actors), the one a :class:`~crestrl.training.trainer.Trainer` steps; asked to
collect, it loads the learner's latest actor weights, steps its worlds ``chunk`` env steps
(action repeat, exploration noise, frozen cell types) and returns the closed decisions and the
finished episodes. The learner (:class:`DistributedTrainer`, in the driver) stores them in its
replay memories and updates. DDPG is off-policy, so the learner keeps updating while the
workers collect; it keeps the single-process ratio of updates to data (one learning round of
``updates_per_step`` updates per ``n_worlds * action_repeat`` env steps collected).

Two schedules:

- default, asynchronous: a worker that returns gets the newest weights at once and collects
  again; the learner updates in between. Which worker's data arrives first, and with which
  weights it was collected, depends on timing: runs are not reproducible.
- ``deterministic``: rounds in lock step: every worker collects one chunk with the same
  weights, the learner stores the chunks in worker order and then updates. The same seed and
  worker count give the same run, weights and logs (the wall times aside); the learner waits
  for the slowest worker.

Worker w explores with its own seed (spawned from the run's seed and w) and starts its own
episodes. Logs, checkpoints and ``final/`` are the learner's, as in a single-process run.
"""

from __future__ import annotations

import time
import tomllib
from pathlib import Path
from typing import Any

import numpy as np

from crestrl.config import Config, resolve_config
from crestrl.seeding import derived_seed
from crestrl.threads import limit_threads
from crestrl.training.collector import Collector, Episode
from crestrl.training.trainer import Trainer

__all__ = ["DistributedTrainer", "RolloutWorker", "worker_cpus"]

#: Env steps a worker collects per request (times its n_worlds world-steps).
DEFAULT_CHUNK = 50


def worker_cpus(config: Config) -> int:
    """CPUs one worker uses: its simulator threads and its actors' torch threads."""
    return max(1, config.train.sim_threads, config.leader_agent.torch_threads)


class RolloutWorker:
    """Steps ``train.n_worlds`` worlds with the weights it is given (a Ray actor's class).

    Its :class:`~crestrl.training.collector.Collector` keeps the closed decisions to send
    instead of storing them; the learning is the learner's.
    """

    def __init__(self, config_toml: str, index: int) -> None:
        config = resolve_config(tomllib.loads(config_toml), label="rollout worker")
        limit_threads(worker_cpus(config))
        seed = derived_seed(config.seed, 1000 + index)
        self.sent: dict[str, list[tuple[Any, ...]]] = {}
        self.collector = Collector(config.replace(seed=seed), store=self._keep)
        self.index = index

    def _keep(self, name: str, *transitions: Any) -> None:
        self.sent.setdefault(name, []).append(tuple(np.array(t) for t in transitions))

    def collect(self, weights: dict[str, Any], env_steps: int, chunk: int) -> dict[str, Any]:
        """Load the actors' ``weights``, step ``chunk`` env steps, return what was collected.

        ``env_steps``: the learner's count, which the exploration noise decays over.
        """
        import torch

        c = self.collector
        for name, state in weights.items():
            c.agents[name].actor.load_state_dict({k: torch.from_numpy(v) for k, v in state.items()})
        start = time.perf_counter()
        episodes: list[Episode] = []
        for i in range(chunk):
            episodes += c.step(env_steps + i * c.env.n_worlds)
        seconds = time.perf_counter() - start
        sent = {
            name: tuple(np.concatenate([t[i] for t in parts]) for i in range(5))
            for name, parts in self.sent.items()
        }
        self.sent = {}
        return {
            "worker": self.index,
            "transitions": sent,
            "episodes": episodes,
            "env_steps": chunk * c.env.n_worlds,
            "seconds": seconds,
        }


class DistributedTrainer(Trainer):
    """The learner of a run whose transitions come from ``workers`` Ray actors."""

    def __init__(
        self,
        config: Config,
        run_dir: Path,
        *,
        workers: int,
        deterministic: bool = False,
        chunk: int = DEFAULT_CHUNK,
        evaluate: Any = None,
    ) -> None:
        import ray

        super().__init__(config, run_dir, evaluate=evaluate)
        self.deterministic = deterministic
        self.chunk = chunk
        remote = ray.remote(num_cpus=worker_cpus(config))(RolloutWorker)
        self.workers: list[Any] = [remote.remote(config.to_toml(), i) for i in range(workers)]
        self._inflight: dict[Any, int] = {}
        self._rounds_due = 0
        self._collected = self._rounds_counted = 0
        self.collect_seconds = 0.0  # summed over workers: their own stepping time
        self.nodes: set[str] = set()

    def _weights(self) -> dict[str, Any]:
        return {
            name: {k: v.detach().numpy().copy() for k, v in a.actor.state_dict().items()}
            for name, a in self.agents.items()
            if name in self.learning
        }

    def _absorb(self, out: dict[str, Any]) -> None:
        for name, transitions in out["transitions"].items():
            self.agents[name].store(*transitions)
        for ep in out["episodes"]:
            self.record_episode(ep, self.c.episodes)  # one numbering over all workers
        self.c.env_steps += out["env_steps"]
        self.collect_seconds += out["seconds"]
        # as many learning rounds as the single-process loop would do for this much data
        self._collected += out["env_steps"]
        rounds = self._collected // (self.env.n_worlds * self.k)
        self._rounds_due += rounds - self._rounds_counted
        self._rounds_counted = rounds

    def _learn_due(self, at_most: int | None = None) -> None:
        n = self._rounds_due if at_most is None else min(at_most, self._rounds_due)
        for _ in range(n):
            self.learn()
        self._rounds_due -= n

    def step(self) -> None:
        """One exchange with the workers (all of them in lock step when deterministic)."""
        import ray

        if self.deterministic:
            weights = ray.put(self._weights())
            refs = [w.collect.remote(weights, self.c.env_steps, self.chunk) for w in self.workers]
            for out in ray.get(refs):  # in worker order
                self._absorb(out)
            self._learn_due()
            return
        idle = set(range(len(self.workers))) - set(self._inflight.values())
        if idle:
            weights = ray.put(self._weights())
            for i in sorted(idle):
                ref = self.workers[i].collect.remote(weights, self.c.env_steps, self.chunk)
                self._inflight[ref] = i
        # learn while the workers collect; wait for them only when no round is due
        ready, _ = ray.wait(list(self._inflight), num_returns=1, timeout=0)
        while not ready and self._rounds_due:
            self._learn_due(at_most=1)
            ready, _ = ray.wait(list(self._inflight), num_returns=1, timeout=0)
        if not ready:
            ready, _ = ray.wait(list(self._inflight), num_returns=1)
        for ref in ready:
            del self._inflight[ref]
            self._absorb(ray.get(ref))

    def close(self) -> None:
        """End the rollout workers (the Ray actors)."""
        import ray

        for w in self.workers:
            ray.kill(w)
        self.workers = []


def train_distributed(
    config: Config,
    run_dir: Path,
    *,
    workers: int,
    deterministic: bool = False,
    chunk: int = DEFAULT_CHUNK,
    progress: Any = None,
    evaluate: Any = None,
) -> DistributedTrainer:
    """Train into ``run_dir`` (created by the caller) with ``workers`` rollout actors on the
    Ray this process is connected to."""
    trainer = DistributedTrainer(
        config,
        run_dir,
        workers=workers,
        deterministic=deterministic,
        chunk=chunk,
        evaluate=evaluate,
    )
    try:
        trainer.run(progress)
    finally:
        trainer.close()
    return trainer
