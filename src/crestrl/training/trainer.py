"""Training DDPG agents on the batched environment (paper Fig. 3; docs/model/agents.md 2.9).

A :class:`Trainer` is the loop of one run, :meth:`Trainer.run`: its
:class:`~crestrl.training.collector.Collector` steps ``train.n_worlds`` worlds with one DDPG
learner per cell type (:mod:`~crestrl.training.learners`) and fills their replay memories;
after every decision round (``train.action_repeat`` env steps) each learner does
``updates_per_step`` updates; rows go to the logs (:mod:`~crestrl.training.logs`) and
checkpoints to disk (:mod:`~crestrl.training.checkpoint`) on schedule.

A run directory holds ``config.toml`` (resolved, with the seed), ``run.json``, ``progress.csv``
(scalars every ``train.log_every`` env steps), ``episodes.csv`` (one row per finished training
episode), ``tb/`` (TensorBoard, same keys), ``checkpoint/`` (everything needed to continue,
written every ``train.checkpoint_every`` episodes), ``checkpoint.prev/`` (the one before) and
``final/`` (the networks at the end). ``crestrl train --resume RUN`` continues from the newest
checkpoint that verifies and, the run being deterministic, ends exactly where the
uninterrupted run would, networks and logs byte for byte; a run killed before its first
checkpoint starts from the beginning.
"""

from __future__ import annotations

import sys
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from crestrl import numerics
from crestrl.config import Config, load_config
from crestrl.errors import CrestrlError
from crestrl.io import atomic
from crestrl.io.paths import refuse_links, write_path
from crestrl.training.checkpoint import Checkpoints
from crestrl.training.collector import Collector, Episode
from crestrl.training.learners import agent_config
from crestrl.training.logs import UPDATE_KEYS, RunLog, group_key

__all__ = ["Counters", "Trainer", "resume_config", "train_run"]

_COUNTERS = (
    "env_steps",
    "episodes",
    "rounds",
    "wall_seconds",
    "next_log",
    "next_eval",
    "next_checkpoint",
    "progress_rows",
    "episode_rows",
)
_RECENT = ("recent_return", "recent_length", "recent_arrival", "recent_arrived")


def _recent() -> deque[float]:
    return deque(maxlen=100)


@dataclass
class Counters:
    """Where the loop stands: its counts, its schedule, the last 100 episodes' numbers and the
    losses since the last log row."""

    env_steps: int = 0
    episodes: int = 0
    rounds: int = 0
    wall_seconds: float = 0.0
    next_log: int = 0
    next_eval: int = 0
    next_checkpoint: int = 0
    progress_rows: int = 0
    episode_rows: int = 0
    recent_return: deque[float] = field(default_factory=_recent)
    recent_length: deque[float] = field(default_factory=_recent)
    recent_arrival: deque[float] = field(default_factory=_recent)
    recent_arrived: deque[float] = field(default_factory=_recent)
    losses: dict[str, list[float]] = field(default_factory=dict)

    def state_dict(self) -> dict[str, Any]:
        """The counts and the recent episodes' numbers (lists); the losses are left out."""
        state: dict[str, Any] = {k: getattr(self, k) for k in _COUNTERS}
        return state | {k: list(getattr(self, k)) for k in _RECENT}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore what :meth:`state_dict` gave."""
        for k in _COUNTERS:
            setattr(self, k, state[k])
        for k in _RECENT:
            getattr(self, k).clear()
            getattr(self, k).extend(state[k])


class Trainer:
    """The training loop of one run (see the module docstring).

    Args:
        config: the validated scenario, with its ``[train]`` and ``[*_agent]`` sections.
        run_dir: the run directory (must exist).
        evaluate: optional callback ``(trainer) -> dict`` for periodic quick evaluations.
    """

    def __init__(
        self,
        config: Config,
        run_dir: Path,
        *,
        evaluate: Callable[[Trainer], dict[str, float]] | None = None,
    ) -> None:
        # A run's bits depend on the process's numerics mode: it must be the config's.
        numerics.check(config.numerics.portable, f"training {run_dir}")
        self.config = config
        self.run_dir = run_dir
        self.evaluate_cb = evaluate
        self.collector = Collector(config)
        self.env, self.agents = self.collector.env, self.collector.agents
        self.groups, self.learning = self.collector.groups, self.collector.learning
        self.initialised, self.sim_threads = self.collector.initialised, self.collector.sim_threads
        self.k = config.train.action_repeat
        self.c = Counters(next_eval=config.train.eval_every)
        self.log = RunLog(run_dir)
        self.checkpoints = Checkpoints(run_dir, config)
        self._lr_scale = 1.0
        self._last_logs: dict[str, float] = {}

    # ----------------------------------------------------------------- loop

    def run(self, progress: Callable[[Trainer], None] | None = None) -> None:
        """Train until the budget is spent; log, evaluate and checkpoint on schedule."""
        tc, c = self.config.train, self.c
        started = time.perf_counter()
        window = (started, c.env_steps)  # time and env steps of the last log row
        try:
            while not self.done(started):
                self._apply_finetune()
                self._apply_fidelity(c.env_steps)
                self.step()
                if c.env_steps >= c.next_log:
                    c.next_log += tc.log_every
                    window = self._log_row(window, started)
                    if progress is not None:
                        progress(self)
                if c.episodes >= c.next_checkpoint:
                    c.next_checkpoint += tc.checkpoint_every
                    self.checkpoint(started)
        finally:
            c.wall_seconds += time.perf_counter() - started
            self.log.flush()
        self.checkpoint(None)
        self.save_final()

    def step(self) -> None:
        """One env step of every world, its ended episodes logged; one learning round per
        ``action_repeat`` steps of the loop (decisions of worlds that reset mid-round are out
        of phase, so the round is counted on the loop, not on them)."""
        episodes = self.collector.step(self.c.env_steps)
        self.c.env_steps += self.env.n_worlds
        for ep in episodes:
            self.record_episode(ep, ep.index)
        if (self.c.env_steps // self.env.n_worlds) % self.k == 0:
            self.learn()

    def learn(self) -> None:
        """One learning round: ``updates_per_step`` updates of each learning type."""
        self.c.rounds += 1
        for name, agent in self.agents.items():
            if name not in self.learning:
                continue
            logs = agent.train_step()
            for k, v in logs.items():
                self.c.losses.setdefault(f"{name}/{k}", []).append(v)

    def record_episode(self, ep: Episode, number: int) -> None:
        """Count an ended episode and log it as episode ``number`` at the current env step."""
        c = self.c
        c.episodes += 1
        c.recent_return.append(ep.ret)
        c.recent_length.append(ep.steps)
        c.recent_arrived.append(ep.arrived_fraction)
        if np.isfinite(ep.mean_arrival):
            c.recent_arrival.append(ep.mean_arrival)
        self.log.episode(
            [number, c.env_steps, ep.steps, int(ep.terminated), ep.ret, ep.mean_arrival]
        )
        c.episode_rows += 1

    def done(self, started: float) -> bool:
        """Whether the budget is spent: env steps, episodes or minutes (``started``: this session's
        start).
        """
        tc = self.config.train
        if self.c.env_steps >= tc.total_env_steps:
            return True
        if tc.max_episodes and self.c.episodes >= tc.max_episodes:
            return True
        elapsed = self.c.wall_seconds + time.perf_counter() - started
        return bool(tc.max_minutes and elapsed >= 60 * tc.max_minutes)

    # ----------------------------------------------------------------- schedule

    def _apply_finetune(self) -> None:
        tc = self.config.train
        if tc.finetune_fraction <= 0:
            return
        start = (1.0 - tc.finetune_fraction) * tc.total_env_steps
        scale = tc.finetune_lr_factor if self.c.env_steps >= start else 1.0
        if scale != self._lr_scale:
            self._lr_scale = scale
            for name, agent in self.agents.items():
                a = agent_config(self.config, name)
                agent.set_learning_rates(a.actor_lr * scale, a.critic_lr * scale)

    def _apply_fidelity(self, env_steps: int) -> None:
        """Multi-fidelity: from the last ``train.paper_fields_fraction`` of the budget on, the
        worlds run the paper's C3a fields (docs/model/cheap-fields.md 2.18)."""
        tc = self.config.train
        start = (1.0 - tc.paper_fields_fraction) * tc.total_env_steps
        if tc.paper_fields_fraction > 0 and env_steps >= start:
            self.env.world.use_paper_fields()

    # ----------------------------------------------------------------- logs

    def _log_row(self, window: tuple[float, int], started: float) -> tuple[float, int]:
        """Evaluate when due and write a progress row; the new (time, env steps) window."""
        tc, c = self.config.train, self.c
        now = time.perf_counter()
        sps = (c.env_steps - window[1]) / max(now - window[0], 1e-9)
        extra = {}
        if tc.eval_every and c.env_steps >= c.next_eval:
            c.next_eval += tc.eval_every
            if self.evaluate_cb is not None:
                extra = self.evaluate_cb(self)
        row: dict[str, float] = {
            "env_steps": c.env_steps,
            "episodes": c.episodes,
            "updates": sum(a.updates for a in self.agents.values()),
            "wall_seconds": c.wall_seconds + time.perf_counter() - started,
            "charts/steps_per_second": sps,
            "charts/episodic_return": _mean(c.recent_return),
            "charts/episodic_length": _mean(c.recent_length),
            "charts/arrival_steps": _mean(c.recent_arrival),
            "charts/arrived_fraction": _mean(c.recent_arrived),
            "charts/noise_sigma": self._noise_sigma(self.groups[0].name),
            "charts/learning_rate_scale": self._lr_scale,
        }
        # The unprefixed columns: the first cell type's, learning or not (as before the
        # per-type columns; docs/guide/training.md); then each learning type's own.
        first = self.groups[0].name
        for key in UPDATE_KEYS:
            row[key] = _loss_mean(c.losses, first, key)
        for g in self.groups:
            if g.name in self.learning:
                row[group_key(g.name, "charts/noise_sigma")] = self._noise_sigma(g.name)
                for key in UPDATE_KEYS:
                    row[group_key(g.name, key)] = _loss_mean(c.losses, g.name, key)
        c.losses.clear()
        row.update(extra)
        self._last_logs = row
        self.log.progress(row, c.env_steps)
        c.progress_rows += 1
        return now, c.env_steps

    def _noise_sigma(self, group: str) -> float:
        agent = self.agents[group]
        return agent.noise_scale() * agent.config.sigma

    @property
    def last_logs(self) -> dict[str, float]:
        """The numbers of the latest log row (losses, returns, noise scale, ...)."""
        return self._last_logs

    # ----------------------------------------------------------------- state

    def state_dict(self, started: float | None = None) -> dict[str, Any]:
        """What a resume needs besides the learners: the collector's state (worlds and
        decisions in flight), the counters (the wall time including this session's since
        ``started``), the learning-rate scale and the losses not yet logged."""
        counters = self.c.state_dict()
        if started is not None:
            counters["wall_seconds"] += time.perf_counter() - started
        return {
            "collector": self.collector.state_dict(),
            "counters": counters,
            "lr_scale": self._lr_scale,
            "losses": {k: list(v) for k, v in self.c.losses.items()},
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore what :meth:`state_dict` gave (the learners are loaded apart); the learning
        rates follow the fine-tuning schedule at the restored step."""
        self.collector.load_state_dict(state["collector"])
        self.c.load_state_dict(state["counters"])
        self._lr_scale = 1.0
        self._apply_finetune()
        self.c.losses = {k: list(v) for k, v in state["losses"].items()}

    def checkpoint(self, started: float | None) -> None:
        """Write a verified checkpoint (:meth:`Checkpoints.save`)."""
        self.checkpoints.save(self.agents, self.state_dict(started))

    def restore(self) -> None:
        """Continue from the newest checkpoint that verifies; the logs are cut back to match."""
        found = self.checkpoints.newest(list(self.agents))
        if found is not None:
            self.checkpoints.load(found, self.agents, self.load_state_dict)
        # a progress.csv this version cannot append to is refused here, before any message
        added = self.log.truncate(self.c.progress_rows, self.c.episode_rows)
        if found is None:  # killed before its first checkpoint: from the start is where it is
            print(
                f"{self.run_dir} has no checkpoint yet; training it from the beginning",
                file=sys.stderr,
            )
        if added:
            print(
                f"crestrl: {self.run_dir / 'progress.csv'} was written before its columns "
                f"{added[0]} ... {added[-1]} existed; its earlier rows leave them empty",
                file=sys.stderr,
            )
        if found is not None and found.problems:  # only once it loaded: a refusal says no more
            print(
                f"crestrl: {found.problems[0]}; resuming from {found.path} "
                f"(env step {found.manifest['env_steps']})",
                file=sys.stderr,
            )

    def save_final(self) -> None:
        """Write ``final/`` (networks only) and ``final/training.json`` of the training run."""
        out = write_path(self.run_dir, "final")
        out.mkdir(exist_ok=True)
        for name, agent in self.agents.items():
            # A type driven by the rule has no trained network to export.
            if name in self.learning or name in self.initialised:
                agent.save(write_path(out, f"{name}.pt"), include_replay=False)
        atomic.write_json(
            write_path(out, "training.json"),
            {
                "env_steps": self.c.env_steps,
                "episodes": self.c.episodes,
                "updates": {n: a.updates for n, a in self.agents.items()},
                "wall_seconds": self.c.wall_seconds,
                "last_logs": {k: v for k, v in self._last_logs.items() if np.isfinite(v)},
            },
        )


def _mean(values: deque[float]) -> float:
    return float(np.mean(values)) if values else float("nan")


def _loss_mean(losses: dict[str, list[float]], group: str, key: str) -> float:
    """The mean of ``group``'s ``key`` over the updates since the last row (NaN: none)."""
    vals = losses.get(f"{group}/{key}", [])
    return float(np.mean(vals)) if vals else float("nan")


def resume_config(run_dir: Path) -> Config:
    """The config a run directory goes on with: its resolved ``config.toml``."""
    if not (run_dir / "config.toml").is_file():
        raise CrestrlError(f"{run_dir} is not a run directory (no config.toml); nothing to resume")
    return load_config(run_dir / "config.toml")


def train_run(
    config: Config,
    run_dir: Path,
    *,
    resume: bool = False,
    progress: Callable[[Trainer], None] | None = None,
    evaluate: Callable[[Trainer], dict[str, float]] | None = None,
    resumed: Callable[[Trainer], None] | None = None,
) -> Trainer:
    """Train into ``run_dir`` (created by the caller), or continue it with ``resume``.

    With ``resume``, ``config`` is the run's own, resolved once by the caller
    (:func:`resume_config`); a checkpoint written for another one is refused. ``evaluate``: the
    periodic evaluation every ``train.eval_every`` episodes (none without it;
    :func:`crestrl.experiments.evaluate.quick_evaluation` is the one ``crestrl train`` uses).
    ``resumed``: called once a checkpoint has been restored, before training goes on.
    """
    if resume:
        # A run handed over may hold links (final/ -> elsewhere): refused before any write.
        refuse_links(run_dir, f"cannot resume {run_dir}")
    trainer = Trainer(config, run_dir, evaluate=evaluate)
    if resume:
        trainer.restore()
        if resumed is not None:
            resumed(trainer)
    trainer.run(progress)
    return trainer
