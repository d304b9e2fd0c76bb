"""Training DDPG agents on the batched environment (paper Fig. 3; docs/model.md 2.9).

One :class:`Trainer` owns a :class:`~crestrl.envs.batch.BatchEnv` of ``train.n_worlds`` worlds
and one DDPG learner per cell type (all cells of a type share its actor, critic and memory).
Each world holds a decision for ``train.action_repeat`` env steps: the decision's reward is the
discounted sum over its steps and its bootstrap factor gamma^k, 0 when the cell arrived
(termination), gamma^k when the episode was cut at the training cap (truncation bootstraps).
After every decision round each learner does ``updates_per_step`` updates.

A run directory holds ``config.toml`` (resolved, with the seed), ``run.json``, ``progress.csv``
(scalars every ``train.log_every`` env steps), ``episodes.csv`` (one row per finished training
episode), ``tb/`` (TensorBoard, same keys), ``checkpoint/`` (everything needed to continue:
networks, optimisers, replay memories, noise and generator states, the worlds mid-episode,
the loop's counters and the losses not yet logged; written every
``train.checkpoint_every`` episodes), ``checkpoint.prev/`` (the one before) and ``final/``
(the networks at the end). ``crestrl train --resume RUN`` continues from ``checkpoint/`` and,
the run being deterministic, ends exactly where the uninterrupted run would, networks and
logs byte for byte.

A checkpoint is written into ``.checkpoint.tmp/``, its ``manifest.json`` (format version,
size and sha256 of every file, the config's hash, the step) last; only then is
``checkpoint/`` moved to ``checkpoint.prev/`` and the new one moved into place. At every
moment one complete checkpoint exists under one of the two names. Resume verifies the
manifest and falls back to ``checkpoint.prev/`` (saying so on stderr) when ``checkpoint/`` is
missing or damaged; it refuses, naming the file, when neither verifies, and starts from the
beginning when the run was killed before its first checkpoint.
"""

from __future__ import annotations

import csv
import dataclasses
import hashlib
import json
import os
import shutil
import sys
import time
import tomllib
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numba
import numpy as np
from gymnasium.vector import AutoresetMode
from numpy.typing import NDArray

from crestrl._numba_setup import simulator_threads_here
from crestrl.agents.ddpg import DDPG
from crestrl.config import Config, DDPGConfig, load_config
from crestrl.envs import task
from crestrl.envs.batch import BatchEnv
from crestrl.envs.task import FeatureGroup
from crestrl.errors import CrestrlError
from crestrl.io import atomic
from crestrl.io.manifest import ManifestError, verify_manifest, write_manifest
from crestrl.io.paths import refuse_links, write_path
from crestrl.policies.rules import rule_directions
from crestrl.seeding import derived_seed
from crestrl.training.actors import READ_ERRORS as _READ_ERRORS
from crestrl.training.actors import load_agents
from crestrl.training.actors import short_error as _short
from crestrl.world import check_state

__all__ = [
    "CheckpointError",
    "Trainer",
    "agent_config",
    "config_digest",
    "train_run",
]

CHECKPOINT_FORMAT = 1
CHECKPOINT_KIND = "crestrl-checkpoint"
CHECKPOINT_DIR = "checkpoint"
PREVIOUS_DIR = "checkpoint.prev"
STAGING_DIR = ".checkpoint.tmp"
#: Settings a resume may change (the budget, the simulator's threads): left out of the hash.
_RESUMABLE_KEYS = ("total_env_steps", "max_episodes", "max_minutes", "sim_threads")


class CheckpointError(CrestrlError):
    """A checkpoint cannot be written, or none of a run's checkpoints can be resumed from."""


PROGRESS_KEYS = (
    "env_steps",
    "episodes",
    "updates",
    "wall_seconds",
    "charts/steps_per_second",
    "charts/episodic_return",
    "charts/episodic_length",
    "charts/arrival_steps",
    "charts/arrived_fraction",
    "charts/noise_sigma",
    "charts/learning_rate_scale",
    "losses/critic",
    "losses/actor",
    "values/q_mean",
    "values/target_mean",
    "eval/direction_error_deg",
    "eval/mean_arrival_steps",
    "eval/baseline_mean_arrival_steps",
    "eval/mannwhitney_p",
    "eval/arrived_fraction",
)
EPISODE_KEYS = ("episode", "env_steps", "steps", "terminated", "return", "mean_arrival_step")


def agent_config(config: Config, group: str) -> DDPGConfig:
    """The learner settings of a cell type: ``[leader_agent]`` or ``[follower_agent]``."""
    return config.leader_agent if group == "leader" else config.follower_agent


def train_config_for_env(config: Config) -> Config:
    """The scenario as the training env runs it: direction actions, the training step cap.

    The action the worlds take is derived from the learners, not read from ``env.action``
    (the Gymnasium envs' action): each learner's ``[*_agent].action`` sets its actor's output,
    which its actor maps to a unit direction, so the training env always takes directions.
    Likewise a decision is held for ``train.action_repeat`` steps; ``env.action_repeat`` (the
    Gymnasium envs' hold) is 1 here, so the two holds never stack.
    """
    cap = config.train.episode_max_steps or config.episode.max_steps
    return config.replace(
        env=dataclasses.replace(config.env, action="direction", action_repeat=1),
        episode=dataclasses.replace(config.episode, max_steps=cap),
    )


@dataclass
class _Open:
    """Decisions in flight of one cell type, per (world, cell)."""

    obs: NDArray[np.float32]
    raw: NDArray[np.float32]
    reward: NDArray[np.float64]
    steps: NDArray[np.int64]
    live: NDArray[np.bool_]


@dataclass
class _Counters:
    env_steps: int = 0
    episodes: int = 0
    rounds: int = 0
    wall_seconds: float = 0.0
    next_log: int = 0
    next_eval: int = 0
    next_checkpoint: int = 0
    progress_rows: int = 0
    episode_rows: int = 0
    recent_return: deque[float] = field(default_factory=lambda: deque(maxlen=100))
    recent_length: deque[float] = field(default_factory=lambda: deque(maxlen=100))
    recent_arrival: deque[float] = field(default_factory=lambda: deque(maxlen=100))
    recent_arrived: deque[float] = field(default_factory=lambda: deque(maxlen=100))
    losses: dict[str, list[float]] = field(default_factory=dict)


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
        self.config = config
        self.run_dir = run_dir
        self.evaluate_cb = evaluate
        tc = config.train
        self.k = tc.action_repeat
        # Both cores for the C3a fields, one thread for C3a-free worlds or under a spinning
        # threading layer (crestrl._numba_setup.simulator_threads; docs/model.md 2.9).
        self.sim_threads = simulator_threads_here(tc.sim_threads, c3a=config.c3a.enabled)
        numba.set_num_threads(self.sim_threads)
        self.env = BatchEnv(
            train_config_for_env(config),
            tc.n_worlds,
            seed=derived_seed(config.seed, 99),
            keep_finished=False,
            autoreset_mode=AutoresetMode.SAME_STEP,
        )
        self.groups: tuple[FeatureGroup, ...] = self.env.groups
        self.agents: dict[str, DDPG] = {}
        for gi, g in enumerate(self.groups):
            self.agents[g.name] = DDPG(
                g.dim, agent_config(config, g.name), seed=derived_seed(config.seed, gi)
            )
        self.initialised: set[str] = set()
        if tc.init_from:
            self.initialised = self._init_from(Path(tc.init_from))
        present = [g.name for g in self.groups]
        self.learning = {n for n in present if not tc.learn or n in tc.learn}
        if not self.learning:
            raise CrestrlError(
                f"train.learn = {list(tc.learn)} names no cell type of this scenario "
                f"(present: {present})"
            )
        nb = tc.n_worlds
        self.left = np.zeros(nb, dtype=np.int64)
        self.directions = np.zeros((nb, self.env.n_cells, 2))
        self.ep_return = np.zeros(nb)
        self.open: dict[str, _Open] = {}
        for g in self.groups:
            a = self.agents[g.name]
            self.open[g.name] = _Open(
                obs=np.zeros((nb, g.count, g.dim), np.float32),
                raw=np.zeros((nb, g.count, a.raw_dim), np.float32),
                reward=np.zeros((nb, g.count)),
                steps=np.zeros((nb, g.count), np.int64),
                live=np.zeros((nb, g.count), bool),
            )
        self.c = _Counters(next_eval=tc.eval_every)
        self.obs = self.env.reset()
        for g in self.groups:
            self.agents[g.name].reset_noise(n_slots=nb * g.count)
        self._lr_scale = 1.0
        self._writer: Any = None
        self._last_logs: dict[str, float] = {}
        # Whether checkpoint/ is known complete (written or verified by this process), so that
        # the next checkpoint may demote it to checkpoint.prev/.
        self._checkpoint_sound = False

    def _init_from(self, run: Path) -> set[str]:
        """Copy the networks of a previous run into the learners of the same cell types.

        Observations may have gained features since (a 3.1 leader sees (x, y, Sdf1), a CoA
        leader also C3a): the new input columns start at zero weight, so the transferred
        network first acts exactly as before and learns to use the new cue.
        """
        src = load_agents(run)
        src_cfg_path = run / "config.toml"
        src_groups = (
            {g.name: g for g in task.feature_groups(load_config(src_cfg_path))}
            if src_cfg_path.exists()
            else {}
        )
        done: set[str] = set()
        for g in self.groups:
            if g.name not in src:
                continue
            agent = self.agents[g.name]
            state = src[g.name].state_dict(include_replay=False)
            old = src_groups.get(g.name)
            old_features = old.features if old is not None else g.features
            nets = ("actor", "critic", "actor_target", "critic_target")
            keep = {
                k: widen_inputs(state[k], old_features, g.features, agent.obs_dim) for k in nets
            }
            agent_state = agent.state_dict(include_replay=True)
            agent_state.update(keep)
            agent.load_state_dict(agent_state)
            done.add(g.name)
        return done

    # ----------------------------------------------------------------- loop

    def _decide(self, need: NDArray[np.bool_]) -> None:
        """New exploring decisions for the worlds in ``need``."""
        moving = self.env.sensing.moving
        for g in self.groups:
            if g.name not in self.learning:
                continue
            agent = self.agents[g.name]
            agent.env_steps = self.c.env_steps  # the noise decays over env steps
            o = self.obs[g.name]
            nb, n, d = o.shape
            raw, dirs = agent.act(o.reshape(nb * n, d), explore=True)
            raw3 = raw.reshape(nb, n, -1)
            op = self.open[g.name]
            op.obs[need] = o[need]
            op.raw[need] = raw3[need]
            op.reward[need] = 0.0
            op.steps[need] = 0
            op.live[need] = moving[need][:, g.cells]
            sel = self.directions[:, g.cells]
            sel[need] = dirs.reshape(nb, n, 2)[need]
            self.directions[:, g.cells] = sel
        self.left[need] = self.k

    def step(self) -> None:
        """One env step of every world, closing and storing the decisions that end in it."""
        need = self.left <= 0
        if need.any():
            self._decide(need)
        self._act_frozen()
        # Truncation needs no case of its own: only arrival (termination) zeroes the bootstrap.
        obs, rewards, arrived, _truncated, info = self.env.step(self.directions)
        check_state(self.env.world, lambda b: int(self.env.episode_index[b]))
        self.left -= 1
        ended = info["ended"]
        round_end = self.left <= 0
        self.c.env_steps += self.env.n_worlds
        self.ep_return += rewards.mean(axis=1)
        for g in self.groups:
            if g.name not in self.learning:
                continue
            agent = self.agents[g.name]
            gamma = agent.config.gamma
            op = self.open[g.name]
            r = rewards[:, g.cells]
            op.reward += np.where(op.live, (gamma**op.steps) * r, 0.0)
            op.steps += op.live
            term = arrived[:, g.cells]
            close = op.live & (term | ended[:, None] | round_end[:, None])
            if close.any():
                nxt = info["final_obs"][g.name]
                disc = agent.discount(op.steps[close], term[close])
                self._store(
                    g.name, op.obs[close], op.raw[close], op.reward[close], nxt[close], disc
                )
                op.live &= ~close
        for b in np.flatnonzero(ended).tolist():
            self._episode_done(b, info)
            self.left[b] = 0  # the new episode decides at once
            for g in self.groups:
                n = g.count
                self.agents[g.name].reset_noise(slots=np.arange(b * n, (b + 1) * n))
        self.obs = obs
        # One learning round per k env steps of the loop (decisions of worlds that reset
        # mid-round are out of phase, so the round is counted on the loop, not on them).
        if (self.c.env_steps // self.env.n_worlds) % self.k == 0:
            self._learn()

    def _store(self, name: str, *transitions: NDArray[Any]) -> None:
        """Hand closed decisions (obs, raw, reward, next_obs, discount) to learner ``name``."""
        self.agents[name].store(*transitions)

    def _act_frozen(self) -> None:
        """Directions of the types that do not learn, decided every step without noise."""
        frozen = [g for g in self.groups if g.name not in self.learning]
        if not frozen:
            return
        s = self.env.sensing
        for g in frozen:
            if g.name in self.initialised:
                o = self.obs[g.name]
                nb, n, d = o.shape
                dirs = self.agents[g.name].policy_directions(
                    o.reshape(nb * n, d), target=self.config.train.use_target_actor
                )
                self.directions[:, g.cells] = dirs.reshape(nb, n, 2)
            else:
                self.directions[:, g.cells] = rule_directions(s, self.env.world.w_local, g.cells)

    def _learn(self) -> None:
        self.c.rounds += 1
        for name, agent in self.agents.items():
            if name not in self.learning:
                continue
            logs = agent.train_step()
            for k, v in logs.items():
                self.c.losses.setdefault(f"{name}/{k}", []).append(v)

    def _episode_done(self, b: int, info: dict[str, Any]) -> None:
        self.c.episodes += 1
        steps = int(info["steps"][b])
        arr = info["arrival_step"][b]
        arrived = arr[arr >= 0]
        mean_arr = float(arrived.mean()) if arrived.size else float("nan")
        ret = float(self.ep_return[b])
        self.ep_return[b] = 0.0
        self.c.recent_return.append(ret)
        self.c.recent_length.append(steps)
        self.c.recent_arrived.append(float(arrived.size) / arr.size)
        if arrived.size:
            self.c.recent_arrival.append(mean_arr)
        self._append_csv(
            "episodes.csv",
            EPISODE_KEYS,
            [
                int(info["episode_index"][b]),
                self.c.env_steps,
                steps,
                int(bool(info["terminated"][b])),
                ret,
                mean_arr,
            ],
        )
        self.c.episode_rows += 1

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
        worlds run the paper's C3a fields (docs/model.md 2.18)."""
        tc = self.config.train
        start = (1.0 - tc.paper_fields_fraction) * tc.total_env_steps
        if tc.paper_fields_fraction > 0 and env_steps >= start:
            self.env.world.use_paper_fields()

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

    def run(self, progress: Callable[[Trainer], None] | None = None) -> None:
        """Train until the budget is spent; checkpoint, log and evaluate on schedule."""
        tc = self.config.train
        started = time.perf_counter()
        window_t, window_steps = started, self.c.env_steps
        try:
            while not self.done(started):
                self._apply_finetune()
                self._apply_fidelity(self.c.env_steps)
                self.step()
                if self.c.env_steps >= self.c.next_log:
                    now = time.perf_counter()
                    sps = (self.c.env_steps - window_steps) / max(now - window_t, 1e-9)
                    window_t, window_steps = now, self.c.env_steps
                    self.c.next_log += tc.log_every
                    extra = {}
                    if tc.eval_every and self.c.env_steps >= self.c.next_eval:
                        self.c.next_eval += tc.eval_every
                        if self.evaluate_cb is not None:
                            extra = self.evaluate_cb(self)
                    self._log(sps, started, extra)
                    if progress is not None:
                        progress(self)
                if self.c.episodes >= self.c.next_checkpoint:
                    self.c.next_checkpoint += tc.checkpoint_every
                    self.checkpoint(started)
        finally:
            self.c.wall_seconds += time.perf_counter() - started
            if self._writer is not None:
                self._writer.flush()
        self.checkpoint(None)
        self.save_final()

    # ----------------------------------------------------------------- logs

    def _writer_or_none(self) -> Any:
        if self._writer is None:
            try:
                from torch.utils.tensorboard import SummaryWriter
            except ImportError:  # tensorboard is an optional part of the train extra
                return None
            # purge_step drops events a killed run wrote after its last checkpoint
            self._writer = SummaryWriter(
                str(write_path(self.run_dir, "tb")), purge_step=self.c.env_steps or None
            )
        return self._writer

    def _append_csv(self, name: str, header: tuple[str, ...], row: list[Any]) -> None:
        path = write_path(self.run_dir, name)
        new = not path.exists()
        with path.open("a", newline="") as fh:
            w = csv.writer(fh)
            if new:
                w.writerow(header)
            w.writerow(["" if isinstance(v, float) and np.isnan(v) else v for v in row])

    def _log(self, sps: float, started: float, extra: dict[str, float]) -> None:
        c = self.c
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
            "charts/noise_sigma": self._noise_sigma(),
            "charts/learning_rate_scale": self._lr_scale,
        }
        first = self.groups[0].name
        for key in ("losses/critic", "losses/actor", "values/q_mean", "values/target_mean"):
            vals = c.losses.get(f"{first}/{key}", [])
            row[key] = float(np.mean(vals)) if vals else float("nan")
        c.losses.clear()
        row.update(extra)
        self._last_logs = row
        self._append_csv(
            "progress.csv", PROGRESS_KEYS, [row.get(k, float("nan")) for k in PROGRESS_KEYS]
        )
        c.progress_rows += 1
        writer = self._writer_or_none()
        if writer is not None:
            for k, v in row.items():
                if "/" in k and np.isfinite(v):
                    writer.add_scalar(k, v, c.env_steps)

    def _noise_sigma(self) -> float:
        agent = self.agents[self.groups[0].name]
        return agent.noise_scale() * agent.config.sigma

    @property
    def last_logs(self) -> dict[str, float]:
        """The numbers of the latest log row (losses, returns, noise scale, ...)."""
        return self._last_logs

    # ----------------------------------------------------------------- checkpoints

    def _state_arrays(self, env: dict[str, Any]) -> dict[str, NDArray[Any]]:
        arrays: dict[str, NDArray[Any]] = {f"world.{k}": v for k, v in env["world"].items()}
        arrays["env.episode_index"] = env["episode_index"]
        arrays["loop.left"] = self.left
        arrays["loop.directions"] = self.directions
        arrays["loop.ep_return"] = self.ep_return
        for name, op in self.open.items():
            for attr in ("obs", "raw", "reward", "steps", "live"):
                arrays[f"open.{name}.{attr}"] = getattr(op, attr)
        return arrays

    def _checkpoint_files(self) -> list[str]:
        return [*(f"{name}.pt" for name in self.agents), "state.npz", "state.json", "config.toml"]

    def _write_checkpoint(self, tmp: Path, started: float | None) -> None:
        for name, agent in self.agents.items():
            _named(tmp / f"{name}.pt", agent.save, tmp / f"{name}.pt", include_replay=True)
        c = self.c
        losses = list(c.losses)
        env = self.env.state_dict()
        arrays = self._state_arrays(env)
        for i, key in enumerate(losses):
            arrays[f"loss.{i}"] = np.asarray(c.losses[key], dtype=np.float64)
        _named(tmp / "state.npz", atomic.save_npz, tmp / "state.npz", **arrays)
        wall = c.wall_seconds + (time.perf_counter() - started if started is not None else 0.0)
        meta = {
            "env_steps": c.env_steps,
            "episodes": c.episodes,
            "rounds": c.rounds,
            "wall_seconds": wall,
            "next_log": c.next_log,
            "next_eval": c.next_eval,
            "next_checkpoint": c.next_checkpoint,
            "progress_rows": c.progress_rows,
            "episode_rows": c.episode_rows,
            "recent_return": list(c.recent_return),
            "recent_length": list(c.recent_length),
            "recent_arrival": list(c.recent_arrival),
            "recent_arrived": list(c.recent_arrived),
            "env_seed_root": env["seed_root"],
            "env_next_episode": env["next_episode"],
            "env_episodes_finished": env["episodes_finished"],
            "lr_scale": self._lr_scale,
            "losses": losses,  # values since the last log row: arrays loss.<i> of state.npz
        }
        _named(tmp / "state.json", atomic.write_json, tmp / "state.json", meta)
        _named(tmp / "config.toml", atomic.write_text, tmp / "config.toml", self.config.to_toml())
        _named(
            tmp / "manifest.json",
            write_manifest,
            tmp,
            kind=CHECKPOINT_KIND,
            version=CHECKPOINT_FORMAT,
            env_steps=c.env_steps,
            episodes=c.episodes,
            config_sha256=config_digest(self.config),
        )

    def checkpoint(self, started: float | None) -> None:
        """Write a verified checkpoint, keeping one complete checkpoint at every moment.

        At most two exist at a time: before the new one is written, the older of the two on
        disk goes (checkpoint.prev/, or a checkpoint/ that did not verify at resume); once the
        new one is complete, checkpoint/ becomes checkpoint.prev/ and the new one checkpoint/.
        """
        run = self.run_dir
        tmp, final, prev = (write_path(run, n) for n in (STAGING_DIR, CHECKPOINT_DIR, PREVIOUS_DIR))
        try:
            if final.exists():
                shutil.rmtree(prev if self._checkpoint_sound else final, ignore_errors=False)
        except FileNotFoundError:
            pass
        except OSError as exc:
            raise CheckpointError(f"cannot remove an old checkpoint: {_os_error(exc)}") from None
        try:
            if tmp.exists():  # left by a killed run; never read, since it may be partial
                shutil.rmtree(tmp)
            tmp.mkdir()
            self._write_checkpoint(tmp, started)
        except OSError as exc:
            shutil.rmtree(tmp, ignore_errors=True)
            kept = next((f"{d} is kept" for d in (final, prev) if d.exists()), "")
            raise CheckpointError(
                f"cannot write the checkpoint: {_os_error(exc)}; "
                + (kept or "no earlier checkpoint exists")
            ) from None
        try:
            if final.exists():
                os.replace(final, prev)  # killed here: checkpoint.prev/ is complete
            os.replace(tmp, final)
            atomic.fsync_dir(run)
        except OSError as exc:
            raise CheckpointError(f"cannot put the checkpoint in place: {_os_error(exc)}") from None
        self._checkpoint_sound = True

    def _check_config(self, ck: Path, manifest: dict[str, Any]) -> None:
        if manifest.get("config_sha256") == config_digest(self.config):
            return
        saved_path = ck / "config.toml"
        diff: list[str] = []
        try:
            saved = _flat(_resumable_table(tomllib.loads(saved_path.read_text("utf-8"))))
            now = _flat(_resumable_table(tomllib.loads(self.config.to_toml())))
            diff = [
                f"{k} = {saved.get(k, '(unset)')} there, {now.get(k, '(unset)')} now"
                for k in sorted(saved.keys() | now.keys())
                if saved.get(k) != now.get(k)
            ]
        except (OSError, ValueError):
            pass
        what = "; ".join(diff[:3]) + (" ..." if len(diff) > 3 else "") if diff else "it differs"
        raise CheckpointError(
            f"{ck} was written for another configuration than {self.run_dir / 'config.toml'} "
            f"({what}); put the setting back or start a new run"
        )

    def _find_checkpoint(self) -> tuple[Path | None, dict[str, Any], list[str]]:
        """The newest checkpoint that verifies, its manifest, and why newer ones did not."""
        problems: list[str] = []
        for name in (CHECKPOINT_DIR, PREVIOUS_DIR):
            ck = self.run_dir / name
            try:
                manifest = verify_manifest(
                    ck,
                    kind=CHECKPOINT_KIND,
                    version=CHECKPOINT_FORMAT,
                    required=self._checkpoint_files(),
                )
                self._check_config(ck, manifest)
            except (ManifestError, CheckpointError) as exc:
                problems.append(str(exc))
                continue
            return ck, manifest, problems
        return None, {}, problems

    def restore(self) -> None:
        """Continue from the newest checkpoint that verifies; logs are cut back to match it."""
        run = self.run_dir
        ck, manifest, problems = self._find_checkpoint()
        if ck is None:
            if any(os.path.lexists(run / n) for n in (CHECKPOINT_DIR, PREVIOUS_DIR)):
                raise CheckpointError(
                    f"cannot resume {run}: {'; '.join(problems)}; start a new run instead"
                )
            # Killed before its first checkpoint: from the start is where it stands.
            print(f"{run} has no checkpoint yet; training it from the beginning", file=sys.stderr)
            _truncate_csv(write_path(run, "progress.csv"), 0)
            _truncate_csv(write_path(run, "episodes.csv"), 0)
            return
        self._checkpoint_sound = ck.name == CHECKPOINT_DIR
        try:
            self._load_checkpoint(ck)
        except CrestrlError:
            raise
        except _READ_ERRORS as exc:
            raise CheckpointError(f"cannot resume from {ck}: {_short(exc)}") from None
        if problems:  # only once the older checkpoint has loaded: a refused resume says no more
            print(
                f"crestrl: {problems[0]}; resuming from {ck} (env step {manifest['env_steps']})",
                file=sys.stderr,
            )

    def _load_checkpoint(self, ck: Path) -> None:
        for name, agent in self.agents.items():
            path = ck / f"{name}.pt"
            try:
                agent.load(path)
            except _READ_ERRORS as exc:
                raise CheckpointError(
                    f"{path} is not a readable checkpoint ({_short(exc)})"
                ) from None
        try:
            meta = json.loads((ck / "state.json").read_bytes())
        except _READ_ERRORS as exc:
            raise CheckpointError(f"{ck / 'state.json'} is not readable ({_short(exc)})") from None
        try:
            with np.load(ck / "state.npz") as z:
                arrays = {k: z[k] for k in z.files}
        except _READ_ERRORS as exc:
            raise CheckpointError(f"{ck / 'state.npz'} is not readable ({_short(exc)})") from None
        world = {k[len("world.") :]: v for k, v in arrays.items() if k.startswith("world.")}
        # absent from checkpoints written before it existed: NaN, as in a fresh world
        world.setdefault("arrival_y", np.full(world["arrival_step"].shape, np.nan))
        self.env.load_state_dict(
            {
                "world": world,
                "episode_index": arrays["env.episode_index"],
                "seed_root": meta["env_seed_root"],
                "next_episode": meta["env_next_episode"],
                "episodes_finished": meta["env_episodes_finished"],
            }
        )
        self.left[...] = arrays["loop.left"]
        self.directions[...] = arrays["loop.directions"]
        self.ep_return[...] = arrays["loop.ep_return"]
        for name, op in self.open.items():
            for attr in ("obs", "raw", "reward", "steps", "live"):
                getattr(op, attr)[...] = arrays[f"open.{name}.{attr}"]
        self.obs = self.env.observe(self.env.sensing)
        c = self.c
        for key in (
            "env_steps",
            "episodes",
            "rounds",
            "wall_seconds",
            "next_log",
            "next_eval",
            "next_checkpoint",
            "progress_rows",
            "episode_rows",
        ):
            setattr(c, key, meta[key])
        c.recent_return.extend(meta["recent_return"])
        c.recent_length.extend(meta["recent_length"])
        c.recent_arrival.extend(meta["recent_arrival"])
        c.recent_arrived.extend(meta["recent_arrived"])
        self._lr_scale = 1.0
        self._apply_finetune()
        c.losses.clear()
        for i, key in enumerate(meta["losses"]):
            c.losses[key] = arrays[f"loss.{i}"].tolist()
        _truncate_csv(write_path(self.run_dir, "progress.csv"), c.progress_rows)
        _truncate_csv(write_path(self.run_dir, "episodes.csv"), c.episode_rows)

    def save_final(self) -> None:
        """Write ``final/`` (networks only) and ``final/summary.json`` of the training run."""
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


def _input_columns(features: tuple[str, ...]) -> list[str]:
    return [f"{f}.{i}" for f in features for i in range(task.FEATURE_DIMS[f])]


def widen_inputs(
    net: dict[str, Any], old: tuple[str, ...], new: tuple[str, ...], obs_dim: int
) -> dict[str, Any]:
    """A network state dict whose first layer takes observation features ``new``.

    Columns of features present in ``old`` are copied, columns of added features are zero;
    inputs after the observation (the critic's action) keep their order. Dropping a feature
    is refused: the old network's behaviour would change silently.
    """
    if tuple(old) == tuple(new):
        return net
    missing = [f for f in old if f not in new]
    if missing:
        raise CrestrlError(
            f"train.init_from: the new observation {list(new)} lacks {missing} that the "
            f"initialising networks were trained on ({list(old)})"
        )
    cols_old, cols_new = _input_columns(old), _input_columns(new)
    if len(cols_new) != obs_dim:
        raise CrestrlError(f"train.init_from: features {list(new)} do not give {obs_dim} inputs")
    first = next(k for k in net if k.endswith(".weight"))  # layer order: "net.0.weight"
    w_old = net[first]
    extra = w_old.shape[1] - len(cols_old)  # critic: the action inputs after the observation
    w_new = w_old.new_zeros((w_old.shape[0], len(cols_new) + extra))
    for j, col in enumerate(cols_new):
        if col in cols_old:
            w_new[:, j] = w_old[:, cols_old.index(col)]
    if extra:
        w_new[:, len(cols_new) :] = w_old[:, len(cols_old) :]
    out = dict(net)
    out[first] = w_new
    return out


def _mean(values: deque[float]) -> float:
    return float(np.mean(values)) if values else float("nan")


def _truncate_csv(path: Path, rows: int) -> None:
    """Keep the header and the first ``rows`` data rows (drop what a killed run wrote later).

    Works on bytes, so the line endings stay as written (the csv module ends rows with CRLF)
    and a row a kill cut short is dropped; a file left without its header is removed.
    """
    if not path.exists():
        return
    data = path.read_bytes()
    lines = data.splitlines(keepends=True)
    keep = [ln for ln in lines[: rows + 1] if ln.endswith(b"\n")]
    if not keep:
        path.unlink()
    elif len(keep) < len(lines) or b"".join(keep) != data:
        atomic.write_stream(path, lambda fh: fh.write(b"".join(keep)))


def config_digest(config: Config) -> str:
    """The sha256 of a resolved config without the settings a resume may change."""
    table = _resumable_table(tomllib.loads(config.to_toml()))
    return hashlib.sha256(json.dumps(table, sort_keys=True).encode()).hexdigest()


def _resumable_table(table: dict[str, Any]) -> dict[str, Any]:
    train = {k: v for k, v in table.get("train", {}).items() if k not in _RESUMABLE_KEYS}
    return {**table, "train": train}


def _flat(table: dict[str, Any], prefix: str = "") -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k, v in table.items():
        if isinstance(v, dict):
            out.update(_flat(v, f"{prefix}{k}."))
        else:
            out[f"{prefix}{k}"] = v
    return out


def _named(path: Path, fn: Callable[..., Any], *args: Any, **kwargs: Any) -> None:
    """``fn(*args, **kwargs)``, an OSError without a file name getting ``path``."""
    try:
        fn(*args, **kwargs)
    except OSError as exc:
        if exc.filename is None:
            raise OSError(exc.errno, exc.strerror, str(path)) from None
        raise


def _os_error(exc: OSError) -> str:
    where = f"{exc.filename}: " if exc.filename else ""
    return f"{where}{exc.strerror or exc}"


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

    ``evaluate``: the periodic evaluation every ``train.eval_every`` episodes (none without it;
    :func:`crestrl.experiments.evaluate.quick_evaluation` is the one ``crestrl train`` uses).
    ``resumed``: called once a checkpoint has been restored, before training goes on.
    """
    if resume:
        # A run handed over may hold links (final/ -> elsewhere): refused before any write.
        refuse_links(run_dir, f"cannot resume {run_dir}")
        config = load_config(run_dir / "config.toml")
    trainer = Trainer(config, run_dir, evaluate=evaluate)
    if resume:
        trainer.restore()
        if resumed is not None:
            resumed(trainer)
    trainer.run(progress)
    return trainer
