"""A training run's checkpoints: written whole or not at all, verified before they are read.

``checkpoint/`` holds everything a run needs to go on: ``GROUP.pt`` for each learner (networks,
targets, Adam state, noise, counters and the replay memory, :meth:`DDPG.save`), ``state.npz``
and ``state.json`` (the rest of the trainer's :meth:`~crestrl.training.trainer.Trainer.state_dict`:
the worlds mid-episode, the decisions in flight, the loop's counters and the losses not yet
logged), ``config.toml`` (the resolved config) and ``manifest.json`` (format version, size and
sha256 of every file, the config's hash, the step). ``checkpoint.prev/`` is the one before.

A checkpoint is written into ``.checkpoint.tmp/``, its manifest last; only then is
``checkpoint/`` moved to ``checkpoint.prev/`` and the new one moved into place, so at every
moment one complete checkpoint exists under one of the two names. A resume verifies the
manifest and falls back to ``checkpoint.prev/`` when ``checkpoint/`` is missing or damaged; it
refuses in one line, naming the file, when neither verifies.

The files keep format 1's names: the worlds' arrays are ``world.NAME`` in ``state.npz``
(:meth:`World.state_dict`), the env's ``env.NAME`` with its seed counters ``env_NAME`` in
``state.json``, the collector's ``loop.NAME`` and ``open.GROUP.NAME``, the pending losses
``loss.I`` (their keys in ``state.json``'s ``losses``); the counters are ``state.json``'s other
entries.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import tomllib
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from crestrl.agents.ddpg import DDPG
from crestrl.config import Config
from crestrl.errors import CrestrlError
from crestrl.io import atomic
from crestrl.io.manifest import ManifestError, verify_manifest, write_manifest
from crestrl.io.paths import write_path
from crestrl.training.actors import READ_ERRORS as _READ_ERRORS
from crestrl.training.actors import short_error as _short

__all__ = [
    "CHECKPOINT_DIR",
    "PREVIOUS_DIR",
    "STAGING_DIR",
    "CheckpointError",
    "Checkpoints",
    "Found",
    "config_digest",
]

CHECKPOINT_FORMAT = 1
CHECKPOINT_KIND = "crestrl-checkpoint"
#: The newest checkpoint of a run directory.
CHECKPOINT_DIR = "checkpoint"
#: The one before it, kept until the next one is complete.
PREVIOUS_DIR = "checkpoint.prev"
#: Where a checkpoint is written before it is moved into place (never read).
STAGING_DIR = ".checkpoint.tmp"
#: Settings a resume may change (the budget, the simulator's threads): left out of the hash.
_RESUMABLE_KEYS = ("total_env_steps", "max_episodes", "max_minutes", "sim_threads")
#: The env's values that state.json holds (as ``env_NAME``); its other entries are arrays.
_ENV_VALUES = ("seed_root", "next_episode", "episodes_finished")


class CheckpointError(CrestrlError):
    """A checkpoint cannot be written, or none of a run's checkpoints can be resumed from."""


@dataclass(frozen=True)
class Found:
    """The newest checkpoint that verifies: its directory, its manifest, and why the newer
    ones did not verify (empty when it is ``checkpoint/``)."""

    path: Path
    manifest: dict[str, Any]
    problems: list[str] = field(default_factory=list)


class Checkpoints:
    """The checkpoints of one run directory, for a run of ``config``."""

    def __init__(self, run_dir: Path, config: Config) -> None:
        self.run_dir = run_dir
        self.config = config
        # Whether checkpoint/ is known complete (written or verified by this process), so that
        # the next checkpoint may demote it to checkpoint.prev/.
        self.sound = False

    def save(self, agents: Mapping[str, DDPG], state: dict[str, Any]) -> None:
        """Write a verified checkpoint of ``agents`` and the trainer's ``state``, keeping one
        complete checkpoint at every moment.

        At most two exist at a time: before the new one is written, the older of the two on
        disk goes (checkpoint.prev/, or a checkpoint/ that did not verify at resume); once the
        new one is complete, checkpoint/ becomes checkpoint.prev/ and the new one checkpoint/.
        """
        run = self.run_dir
        tmp, final, prev = (write_path(run, n) for n in (STAGING_DIR, CHECKPOINT_DIR, PREVIOUS_DIR))
        try:
            if final.exists():
                shutil.rmtree(prev if self.sound else final, ignore_errors=False)
        except FileNotFoundError:
            pass
        except OSError as exc:
            raise CheckpointError(f"cannot remove an old checkpoint: {_os_error(exc)}") from None
        try:
            if tmp.exists():  # left by a killed run; never read, since it may be partial
                shutil.rmtree(tmp)
            tmp.mkdir()
            self._write(tmp, agents, state)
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
        self.sound = True

    def _write(self, tmp: Path, agents: Mapping[str, DDPG], state: dict[str, Any]) -> None:
        for name, agent in agents.items():
            _named(tmp / f"{name}.pt", agent.save, tmp / f"{name}.pt", include_replay=True)
        arrays, meta = _to_files(state)
        _named(tmp / "state.npz", atomic.save_npz, tmp / "state.npz", **arrays)
        _named(tmp / "state.json", atomic.write_json, tmp / "state.json", meta)
        _named(tmp / "config.toml", atomic.write_text, tmp / "config.toml", self.config.to_toml())
        _named(
            tmp / "manifest.json",
            write_manifest,
            tmp,
            kind=CHECKPOINT_KIND,
            version=CHECKPOINT_FORMAT,
            env_steps=meta["env_steps"],
            episodes=meta["episodes"],
            config_sha256=config_digest(self.config),
        )

    def newest(self, groups: list[str]) -> Found | None:
        """The newest checkpoint that verifies, for learners ``groups``; None when the run was
        killed before its first. Refuses in one line when there are some and none verifies."""
        required = [*(f"{name}.pt" for name in groups), "state.npz", "state.json", "config.toml"]
        problems: list[str] = []
        for name in (CHECKPOINT_DIR, PREVIOUS_DIR):
            ck = self.run_dir / name
            try:
                manifest = verify_manifest(
                    ck, kind=CHECKPOINT_KIND, version=CHECKPOINT_FORMAT, required=required
                )
                self._check_config(ck, manifest)
            except (ManifestError, CheckpointError) as exc:
                problems.append(str(exc))
                continue
            self.sound = name == CHECKPOINT_DIR
            return Found(ck, manifest, problems)
        if any(os.path.lexists(self.run_dir / n) for n in (CHECKPOINT_DIR, PREVIOUS_DIR)):
            raise CheckpointError(
                f"cannot resume {self.run_dir}: {'; '.join(problems)}; start a new run instead"
            )
        return None

    def load(
        self,
        found: Found,
        agents: Mapping[str, DDPG],
        apply: Callable[[dict[str, Any]], None],
    ) -> None:
        """Load ``found`` into ``agents`` and, through ``apply``, the trainer's state
        (:meth:`~crestrl.training.trainer.Trainer.load_state_dict`); any failure is one line."""
        ck = found.path
        try:
            for name, agent in agents.items():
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
                raise CheckpointError(
                    f"{ck / 'state.json'} is not readable ({_short(exc)})"
                ) from None
            try:
                with np.load(ck / "state.npz") as z:
                    arrays = {k: z[k] for k in z.files}
            except _READ_ERRORS as exc:
                raise CheckpointError(
                    f"{ck / 'state.npz'} is not readable ({_short(exc)})"
                ) from None
            apply(_from_files(arrays, meta))
        except CrestrlError:
            raise
        except _READ_ERRORS as exc:
            raise CheckpointError(f"cannot resume from {ck}: {_short(exc)}") from None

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


def _to_files(state: dict[str, Any]) -> tuple[dict[str, NDArray[Any]], dict[str, Any]]:
    """state.npz's arrays and state.json's values of a trainer state (format 1's names)."""
    collector = dict(state["collector"])
    env = dict(collector.pop("env"))
    opened = collector.pop("open")
    arrays = {f"world.{k}": v for k, v in env.pop("world").items()}
    arrays |= {f"env.{k}": v for k, v in env.items() if k not in _ENV_VALUES}
    arrays |= {f"loop.{k}": v for k, v in collector.items()}
    arrays |= {f"open.{g}.{k}": v for g, op in opened.items() for k, v in op.items()}
    losses = state["losses"]
    arrays |= {f"loss.{i}": np.asarray(v, dtype=np.float64) for i, v in enumerate(losses.values())}
    meta = {
        **state["counters"],
        **{f"env_{k}": env[k] for k in _ENV_VALUES},
        "lr_scale": state["lr_scale"],
        "losses": list(losses),  # values since the last log row: arrays loss.<i> of state.npz
    }
    return arrays, meta


def _from_files(arrays: dict[str, NDArray[Any]], meta: dict[str, Any]) -> dict[str, Any]:
    """The trainer state that :func:`_to_files` wrote."""
    parts: dict[str, dict[str, Any]] = {"world": {}, "env": {}, "loop": {}}
    opened: dict[str, dict[str, NDArray[Any]]] = {}
    for key, value in arrays.items():
        part, _, name = key.partition(".")
        if part == "open":
            group, _, name = name.partition(".")
            opened.setdefault(group, {})[name] = value
        elif part in parts:
            parts[part][name] = value
    world = parts["world"]
    # absent from checkpoints written before it existed: NaN, as in a fresh world
    world.setdefault("arrival_y", np.full(world["arrival_step"].shape, np.nan))
    env = {"world": world, **parts["env"], **{k: meta[f"env_{k}"] for k in _ENV_VALUES}}
    values = {f"env_{k}" for k in _ENV_VALUES} | {"lr_scale", "losses"}
    return {
        "collector": {"env": env, **parts["loop"], "open": opened},
        "counters": {k: v for k, v in meta.items() if k not in values},
        "lr_scale": meta["lr_scale"],
        "losses": {k: arrays[f"loss.{i}"].tolist() for i, k in enumerate(meta["losses"])},
    }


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
