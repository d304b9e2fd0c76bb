"""Exported actors: the acting networks of a trained run as small, checked data files.

An actor directory holds ``GROUP.npz`` for each cell type with a trained network (the weights
of the actor the run evaluates with: the target actor when ``train.use_target_actor``, else the
online one, and the learner's settings as JSON), the run's resolved ``config.toml``, its
``training.json`` (world steps, episodes), and ``manifest.json`` (size and sha256 of every file,
written last, :mod:`crestrl.io.manifest`). It stands in for a run directory wherever a run's
networks are evaluated (:func:`load_agents`); every file is checked
against the manifest before anything is read, so a damaged file is refused by name.
"""

from __future__ import annotations

import dataclasses
import io
import json
import math
import pickle
import zipfile
from pathlib import Path
from typing import Any

import numpy as np
import torch

from crestrl.agents.ddpg import DDPG, check_saved_shapes
from crestrl.config import MAX_NETWORK_PARAMETERS, DDPGConfig, load_config
from crestrl.errors import CrestrlError
from crestrl.io import atomic
from crestrl.io.manifest import MANIFEST, verify_manifest, write_manifest

__all__ = [
    "ACTORS_FORMAT",
    "ACTORS_KIND",
    "READ_ERRORS",
    "export_actors",
    "is_actor_dir",
    "load_actors",
    "load_agents",
    "short_error",
]

#: The manifest kind of an exported actor directory.
ACTORS_KIND = "crestrl-actors"
#: Its format version (raised when the files change).
ACTORS_FORMAT = 1
_META = "meta"


#: What torch.load, np.load and json raise on a truncated, empty or foreign file.
READ_ERRORS = (
    OSError,
    EOFError,
    ValueError,
    KeyError,
    RuntimeError,
    TypeError,  # a saved config with keys or values of the wrong kind
    pickle.UnpicklingError,
    zipfile.BadZipFile,
)
#: Most bytes of the settings (JSON) of an exported actor.
_MAX_META_BYTES = 2**20


def short_error(exc: BaseException) -> str:
    """``exc`` as one short line (at most 200 characters) for an error message."""
    text = " ".join(str(exc).split()) or type(exc).__name__
    return text if len(text) <= 200 else text[:197] + "..."


def load_agents(run: Path) -> dict[str, DDPG]:
    """The final (or, if training did not finish, the last checkpoint's) learners of a run;
    for an exported actor directory (this module), its checked actors."""
    if is_actor_dir(run):
        return load_actors(run)
    for sub in ("final", "checkpoint"):
        d = run / sub
        found = {p.stem: _read_agent(p) for p in sorted(d.glob("*.pt"))}
        if found:
            return found
    raise CrestrlError(f"{run} holds no trained networks (no final/ or checkpoint/ *.pt files)")


def _read_agent(path: Path) -> DDPG:
    try:
        return DDPG.from_checkpoint(path)
    except READ_ERRORS as exc:
        raise CrestrlError(
            f"{path} is not a readable crestrl network ({short_error(exc)})"
        ) from None


def is_actor_dir(path: Path) -> bool:
    """Whether ``path`` is an actor directory (a manifest at its top, no ``final/``)."""
    return (path / MANIFEST).is_file() and not (path / "final").is_dir()


def _save_actor(agent: DDPG, target: bool, path: Path) -> None:
    net = agent.actor_target if target else agent.actor
    arrays = {k: v.detach().cpu().numpy() for k, v in net.state_dict().items()}
    meta = {
        "obs_dim": agent.obs_dim,
        "config": dataclasses.asdict(agent.config),
        "actor": "target" if target else "online",
    }
    arrays[_META] = np.array(json.dumps(meta))
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    atomic.write_stream(path, lambda fh: fh.write(buf.getvalue()))


def export_actors(run: Path, dest: Path, *, init_from: str = "", continue_from: str = "") -> None:
    """Write the actors of the finished run ``run`` into the new directory ``dest``.

    ``init_from`` and ``continue_from`` replace the run's ``train.init_from`` and
    ``train.continue_from`` in the exported config (names for the stages it started from and
    continued, instead of paths of the machine it trained on).
    """
    cfg = load_config(run / "config.toml")
    agents = load_agents(run)
    dest.mkdir(parents=True)
    for group, agent in sorted(agents.items()):
        _save_actor(agent, cfg.train.use_target_actor, dest / f"{group}.npz")
    named = dataclasses.replace(cfg.train, init_from=init_from, continue_from=continue_from)
    cfg = cfg.replace(train=named)
    atomic.write_text(dest / "config.toml", cfg.to_toml())
    info = run / "final" / "training.json"
    if not info.is_file():
        info = run / "training.json"
    if info.is_file():
        data = info.read_bytes()
        atomic.write_stream(dest / "training.json", lambda fh: fh.write(data))
    write_manifest(dest, kind=ACTORS_KIND, version=ACTORS_FORMAT, groups=sorted(agents))


def _npz_shapes(path: Path) -> dict[str, tuple[tuple[int, ...], np.dtype[Any]]]:
    """Shape and dtype of every array of an .npz, read from the headers alone (no data)."""
    out = {}
    with zipfile.ZipFile(path) as archive:
        for name in archive.namelist():
            with archive.open(name) as fh:
                version = np.lib.format.read_magic(fh)
                if version == (1, 0):
                    shape, _, dtype = np.lib.format.read_array_header_1_0(fh)
                else:
                    shape, _, dtype = np.lib.format.read_array_header_2_0(fh)
            out[name.removesuffix(".npy")] = (shape, dtype)
    return out


def _check_actor_arrays(path: Path) -> None:
    """Refuse an actor file whose arrays exceed the limits, before any of them is read."""
    for name, (shape, dtype) in _npz_shapes(path).items():
        size = math.prod(shape) * dtype.itemsize
        most = _MAX_META_BYTES if name == _META else 4 * MAX_NETWORK_PARAMETERS
        if size > most:
            raise ValueError(
                f"array {name!r} of shape {list(shape)} is {size} bytes; at most {most}"
            )


def _load_actor(path: Path) -> DDPG:
    try:
        _check_actor_arrays(path)
        with np.load(path, allow_pickle=False) as data:
            meta = json.loads(str(data[_META]))
            weights = {k: torch.from_numpy(data[k].copy()) for k in data.files if k != _META}
        saved = dict(meta["config"])
        saved["hidden"] = tuple(saved["hidden"])
        # Acting only: the smallest replay memory the settings allow, not the run's million.
        config = DDPGConfig(**saved)
        check_saved_shapes(meta["obs_dim"], config, [weights])
        small = max(config.learning_starts, config.batch_size, 1)
        config = dataclasses.replace(config, memory_size=min(config.memory_size, small))
        agent = DDPG(meta["obs_dim"], config, seed=0)
        agent.actor.load_state_dict(weights)
        agent.actor_target.load_state_dict(weights)
    except (OSError, ValueError, KeyError, TypeError, RuntimeError, zipfile.BadZipFile) as exc:
        # ValueError includes ConfigError: a shape or setting beyond the limits.
        text = " ".join(str(exc).split()) or type(exc).__name__
        raise CrestrlError(f"{path} is not a readable crestrl actor ({text[:200]})") from None
    return agent


def load_actors(directory: Path) -> dict[str, DDPG]:
    """The actors of an actor directory by cell type, once every file matches its manifest.

    Both the online and the target actor of each returned learner are the exported one, so
    it acts the same whichever ``train.use_target_actor`` says.
    """
    manifest = verify_manifest(
        directory, kind=ACTORS_KIND, version=ACTORS_FORMAT, required=["config.toml"]
    )
    groups = [n[: -len(".npz")] for n in manifest["files"] if n.endswith(".npz")]
    if not groups:
        raise CrestrlError(f"{directory} holds no actors (no .npz files in its manifest)")
    return {g: _load_actor(directory / f"{g}.npz") for g in sorted(groups)}
