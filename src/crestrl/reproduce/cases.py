"""Cases: simulate a policy on a scenario and return one row of metrics per episode.

Episode ``k`` of a case starts from the same generator in every case compared
(``crestrl.seeding.episode_generators(seed, k)``), so CIL and CoA, the learned policy and the
rule, and a start with and without its leaders, begin from identical configurations. Cases
of one config run together as worlds of one batched world (:func:`run_cases`), each exactly as
it runs alone.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import numpy as np
from tqdm import tqdm

from crestrl import metrics
from crestrl.config import Config, load_config
from crestrl.experiments.simulate import Case, SimulationResult, simulate_cases
from crestrl.kinds import FOLLOWER, LEADER, PLACODE
from crestrl.policies import GradientPolicy
from crestrl.policies.learned import LearnedPolicy
from crestrl.world import World

__all__ = [
    "CASE_BATCH",
    "CONTACT_FACTOR",
    "CaseSpec",
    "PolicyFactory",
    "arrival_heights",
    "arrival_rows",
    "direction_rows",
    "episode_rows",
    "follower_progress",
    "leaderless_rows",
    "learned_factory",
    "remove_leaders",
    "rule_factory",
    "run_cases",
    "run_episodes",
]

#: Two cells are in contact for the cluster counts when their centres are closer than this
#: many mean diameters: a little above one, as pressed cells sit just apart
#: (docs/model/collective.md 2.13).
CONTACT_FACTOR = 1.1

#: Builds a policy for a world (as :func:`crestrl.experiments.simulate` takes it).
PolicyFactory = Callable[[Any], Any]


def learned_factory(config: Config, run: Path) -> PolicyFactory:
    """The trained actors of ``run`` acting in worlds of ``config``."""
    from crestrl.training.actors import load_agents

    agents = load_agents(run)
    target = load_config(run / "config.toml").train.use_target_actor
    return lambda world: LearnedPolicy(config, agents, target=target)


def rule_factory(world: Any) -> GradientPolicy:
    """The agent-based model: every cell follows its gradient rule."""
    return GradientPolicy(world.w_local)


def remove_leaders(world: World, worlds: list[int]) -> None:
    """Delete every leader from the just-reset ``worlds`` before step 0 (the 3.3 control)."""
    world.remove_cells(worlds, np.flatnonzero(world.kinds[: world.n_cells] == LEADER))


#: Worlds a case of :func:`run_cases` steps together at most (its episodes beyond wait).
CASE_BATCH = 32


@dataclass(frozen=True)
class CaseSpec:
    """One case of :func:`run_cases`: a policy, ``episodes`` episodes of ``seed``, how many
    trajectories to keep (None: all), and an edit of every start (e.g. removing leaders)."""

    factory: PolicyFactory
    episodes: int
    seed: int
    keep: int | None = None
    edit_start: Callable[[World, list[int]], None] | None = None


def run_cases(
    config: Config,
    specs: Sequence[CaseSpec],
    desc: str,
    *,
    c3a_every: int = 0,
    progress: bool = True,
    c3a_fields: Literal["paper", "declared"] = "paper",
) -> list[SimulationResult]:
    """The cases of one config together, as worlds of one batched world, with one progress
    bar (none without ``progress``); case by case the same episodes as :func:`run_episodes`
    gives each alone (:func:`crestrl.experiments.simulate.simulate_cases`, which also says
    what ``c3a_fields`` chooses)."""
    bar = tqdm(total=sum(s.episodes for s in specs), desc=desc, unit="ep", disable=not progress)
    cases = [
        Case(
            s.factory,
            s.episodes,
            s.seed,
            save_trajectories=s.episodes if s.keep is None else s.keep,
            batch=min(s.episodes, CASE_BATCH),
            progress=lambda k, ep: bar.update(1),
            edit_start=s.edit_start,
        )
        for s in specs
    ]
    with bar:
        return simulate_cases(config, cases, c3a_every=c3a_every, c3a_fields=c3a_fields)


def run_episodes(
    config: Config,
    factory: PolicyFactory,
    episodes: int,
    seed: int,
    desc: str,
    *,
    c3a_every: int = 0,
    keep: int | None = None,
    edit_start: Callable[[World, list[int]], None] | None = None,
) -> SimulationResult:
    """``episodes`` episodes of ``seed`` with a progress bar, keeping their trajectories."""
    spec = CaseSpec(factory, episodes, seed, keep=keep, edit_start=edit_start)
    return run_cases(config, [spec], desc, c3a_every=c3a_every)[0]


def _v0(config: Config) -> float:
    p = config.physics
    return metrics.terminal_speed(p.force_gain, p.mass, p.tau)


def _reference(config: Config) -> metrics.ProgressReference:
    return "row" if config.placodes.layout == "top_row" else "nearest_placode"


def follower_progress(
    traj: Any, arrival: np.ndarray, config: Config, at: int | None = None
) -> dict[str, float]:
    """``follower_distance_closed``: mean over followers of the distance toward the placodes
    (:func:`crestrl.metrics.cell_progress`) closed by frame ``at`` (None: the last; an
    arrived follower keeps what it closed until it arrived); ``follower_arrived_fraction``:
    followers arrived by then; ``progress_step``: the frame they are measured at."""
    kinds = traj.kinds[traj.kinds != PLACODE]
    followers = kinds == FOLLOWER
    progress = metrics.cell_progress(traj, reference=_reference(config))
    frame = len(progress) - 1 if at is None else min(at, len(progress) - 1)
    arrived = (arrival[followers] >= 0) & (arrival[followers] <= frame)
    return {
        "follower_distance_closed": float(progress[frame][followers].mean()),
        "follower_arrived_fraction": float(arrived.mean()),
        "progress_step": frame,
    }


def arrival_heights(heights: Sequence[float | None]) -> dict[str, float | None]:
    """``arrival_height``: the mean height (y of the centre) at which an episode's NC cells
    were counted arrived, and ``lowest_arrival_height``: the lowest (None: none arrived).
    The columns ``crestrl map`` maps (:data:`crestrl.reproduce.mapping.MEASURES`)."""
    ys = [float(y) for y in heights if y is not None]
    if not ys:
        return {"arrival_height": None, "lowest_arrival_height": None}
    return {"arrival_height": float(np.mean(ys)), "lowest_arrival_height": min(ys)}


def episode_rows(
    res: SimulationResult, config: Config, horizon: int | None = None, **labels: Any
) -> list[dict[str, Any]]:
    """One row per episode: ``labels``, ``episode``, ``steps``, the collective metrics and
    the heights at which cells were counted arrived (:func:`arrival_heights`); with
    followers, their progress by step ``horizon`` (None: the episode's end)."""
    rows = []
    for k, ep in enumerate(res.episodes):
        traj = ep.trajectory
        assert traj is not None
        summary = metrics.summarize(
            traj, v0=_v0(config), reference=_reference(config), contact_factor=CONTACT_FACTOR
        )
        row: dict[str, Any] = {**labels, "episode": k, "steps": ep.steps, **summary}
        kinds = traj.kinds[: config.n_cells]
        arr = np.array([-1 if s is None else s for s in ep.arrival_steps])
        row["leaders_all_arrived"] = bool(np.all(arr[kinds == LEADER] >= 0))
        row["all_arrived"] = bool(np.all(arr >= 0))
        row.update(arrival_heights(ep.arrival_heights))
        if config.followers.count:
            clusters = metrics.cluster_count(traj, contact_factor=CONTACT_FACTOR, select=FOLLOWER)
            every = metrics.cluster_count(traj, contact_factor=CONTACT_FACTOR)
            for t in (100, 500):
                row[f"follower_clusters_at_{t}"] = int(clusters[min(t, len(clusters) - 1)])
            for t in (100, 500):
                row[f"nc_clusters_at_{t}"] = int(every[min(t, len(every) - 1)])
            row.update(follower_progress(traj, arr[: config.n_cells], config, horizon))
        rows.append(row)
    return rows


def leaderless_rows(res: SimulationResult, config: Config, **labels: Any) -> list[dict[str, Any]]:
    """Rows of the episodes run with the leaders removed: the followers' progress only."""
    rows = []
    for k, ep in enumerate(res.episodes):
        assert ep.trajectory is not None
        arr = np.array([-1 if s is None else s for s in ep.arrival_steps])
        rows.append(
            {
                **labels,
                "episode": k,
                "steps": ep.steps,
                **follower_progress(ep.trajectory, arr, config),
            }
        )
    return rows


def direction_rows(result: dict[str, Any]) -> list[dict[str, Any]]:
    """One row per grid point of :func:`crestrl.experiments.evaluate.direction_errors`."""
    from crestrl.experiments.evaluate import angle_deg

    errors = angle_deg(
        np.asarray(result["learned_directions"]), np.asarray(result["gradient_directions"])
    )
    pts = np.asarray(result["grid_points"])
    return [
        {"point": i, "x": float(p[0]), "y": float(p[1]), "error_deg": float(e)}
        for i, (p, e) in enumerate(zip(pts, errors, strict=True))
    ]


def arrival_rows(result: dict[str, Any]) -> list[dict[str, Any]]:
    """One row per shared start of :func:`crestrl.experiments.evaluate.arrival_comparison`."""
    return [
        {"episode": k, "learned": a, "rule": b}
        for k, (a, b) in enumerate(
            zip(result["arrival_steps"], result["baseline_arrival_steps"], strict=True)
        )
    ]
