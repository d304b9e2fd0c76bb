"""How far the cheap C3a schemes sense from the paper's fields, along real trajectories.

:func:`record` runs the agent-based model on the paper's fields and keeps, for every step, the
cell positions and states and the C3a gradient every cell sensed. :func:`replay` moves the
cells of a world of another ``c3a.scheme`` along the same positions (the fields are solved, the
cells are not moved by them) and returns what they would have sensed; :func:`compare` gives the
angle between the two sensed directions over the moving cells (mean, 95th percentile) and the
fraction of cell-steps where one side has no cue (a zero gradient) and the other has one.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from crestrl.config import Config, with_paper_fields
from crestrl.fields.gradient import UNIT_EPS
from crestrl.kinds import MOVING
from crestrl.policies.rules import GradientPolicy
from crestrl.seeding import episode_generators
from crestrl.world import World

__all__ = ["Recording", "compare", "record", "replay", "scheme_config"]

Array = NDArray[np.float64]


@dataclass(frozen=True)
class Recording:
    """Frames ``t = 1 .. T`` of ``E`` episodes run side by side (one world each).

    ``positions`` (T, E, N, 2) and ``states`` (T, E, N) after each step; ``stepped`` (T, E) the
    worlds that took the step; ``c3a`` (T, E, N, 2) the raw C3a gradient sensed after it.
    """

    start: Array
    positions: Array
    states: NDArray[np.int8]
    stepped: NDArray[np.bool_]
    c3a: Array


def record(config: Config, episodes: int, seed: int, steps: int) -> Recording:
    """Run ``episodes`` agent-based episodes (starts of ``seed``) for up to ``steps`` steps on
    the paper's fields and record them (see :class:`Recording`)."""
    cfg = with_paper_fields(config)
    world = World(cfg, episodes)
    gens = [episode_generators(seed, k) for k in range(episodes)]
    sensing = world.reset([g[0] for g in gens])
    policy = GradientPolicy(world.w_local)
    for b, g in enumerate(gens):
        policy.reset(b, g[1])
    start = world.cell_positions.copy()
    frames: dict[str, list[Any]] = {"positions": [], "states": [], "stepped": [], "c3a": []}
    for _ in range(steps):
        if world.ended.all():
            break
        out = world.step(policy.act(sensing), sensing)
        sensing = world.sense()
        frames["positions"].append(world.cell_positions.copy())
        frames["states"].append(world.states[:, : world.n_cells].copy())
        frames["stepped"].append(out.stepped.copy())
        frames["c3a"].append(sensing.c3a * sensing.c3a_norm[..., None])
    return Recording(start=start, **{k: np.asarray(v) for k, v in frames.items()})


def replay(config: Config, rec: Recording) -> Array:
    """The raw C3a gradients (T, E, N, 2) the cells of ``rec`` sense on ``config``'s fields."""
    world = World(config, rec.positions.shape[1])
    world.reset(positions=rec.start)
    nc = world.n_cells
    out = np.zeros_like(rec.c3a)
    for t in range(rec.positions.shape[0]):
        world.positions[:, :nc] = rec.positions[t]
        world.states[:, :nc] = rec.states[t]
        world.advance_c3a(np.flatnonzero(rec.stepped[t]))
        s = world.sense()
        out[t] = s.c3a * s.c3a_norm[..., None]
    return out


def _angles(a: Array, b: Array) -> Array:
    cos = (a * b).sum(-1) / (np.hypot(*a.T).T * np.hypot(*b.T).T)
    return np.degrees(np.arccos(np.clip(cos, -1.0, 1.0)))


def compare(
    rec: Recording, sensed: Array, cells: NDArray[np.bool_] | None = None
) -> dict[str, float]:
    """Sensed directions of ``sensed`` against the recorded ones, over moving cells of stepped
    worlds (and ``cells`` (N,) when given): ``mean_deg``, ``p95_deg`` (angle where both have a
    cue), ``no_cue_disagreement`` (fraction where exactly one has none), ``cell_steps``."""
    live = (rec.states == MOVING) & rec.stepped[..., None]
    if cells is not None:
        live &= cells
    ref, got = rec.c3a[live], sensed[live]
    cue_ref = np.hypot(*ref.T) > UNIT_EPS
    cue_got = np.hypot(*got.T) > UNIT_EPS
    both = cue_ref & cue_got
    ang = _angles(ref[both], got[both]) if both.any() else np.zeros(0)
    return {
        "mean_deg": float(ang.mean()) if ang.size else 0.0,
        "p95_deg": float(np.percentile(ang, 95)) if ang.size else 0.0,
        "no_cue_disagreement": float((cue_ref != cue_got).mean()) if live.any() else 0.0,
        "no_cue_fraction": float((~cue_ref).mean()) if live.any() else 0.0,
        "cell_steps": int(live.sum()),
    }


def scheme_config(config: Config, **c3a: Any) -> Config:
    """``config`` with ``c3a.*`` keys replaced (e.g. ``scheme="window"``), validated again."""
    from crestrl.config import resolve_config

    raw = config.to_dict()
    raw["c3a"] = {**raw["c3a"], **c3a}
    return resolve_config(raw, label="c3a scheme")
