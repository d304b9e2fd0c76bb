"""Evaluate a trained run against the agent-based model (paper 3.1: Fig. 4A/B and Fig. S1).

Two measures: the learned force directions on a 20 x 20 grid of positions against the Sdf1
gradient directions (and against the straight line to the nearest placode, interior and
near-wall points apart: docs/model/measured.md 2.16), and the arrival steps of the learned policy
and of the agent-based model from the same random starts (episode k of the seed for both), compared
with a two-sided Mann-Whitney U test.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray
from scipy.stats import mannwhitneyu

from crestrl.agents.ddpg import DDPG
from crestrl.config import Config
from crestrl.envs import task
from crestrl.experiments.simulate import Case, SimulationResult, simulate_cases
from crestrl.fields.gradient import unit
from crestrl.policies import GradientPolicy
from crestrl.policies.learned import LearnedPolicy
from crestrl.world import World

if TYPE_CHECKING:
    from crestrl.training.trainer import Trainer

__all__ = [
    "angle_deg",
    "arrival_comparison",
    "direction_errors",
    "evaluate_agents",
    "grid_points",
    "quick_evaluation",
    "write_evaluation_figures",
    "write_evaluation_tables",
]


def grid_points(size: float, n: int = 20) -> NDArray[np.float64]:
    """Centres of an n x n grid of cells over the box, (n * n, 2), row by row from the bottom."""
    g = (np.arange(n) + 0.5) * size / n
    return np.array([(x, y) for y in g for x in g])


def angle_deg(a: NDArray[np.float64], b: NDArray[np.float64]) -> NDArray[np.float64]:
    """Angle in degrees between the directions of ``a`` and ``b`` (..., 2), row by row."""
    cos = np.clip((unit(a) * unit(b)).sum(-1), -1.0, 1.0)
    return np.degrees(np.arccos(cos))


def direction_errors(
    config: Config, agent: DDPG, *, n: int = 20, target: bool = False
) -> dict[str, Any]:
    """Mean absolute angle (degrees) between the leader policy and reference directions.

    Returns ``direction_error_deg`` (against the Sdf1 gradient, all n * n points), the same
    for interior points and for points within one diameter of a wall, the errors against the
    straight line to the nearest placode, and the arrays behind the Fig. 4 map.
    """
    world = World(config)
    pts = grid_points(config.box.size, n)
    probe = world.probe(pts)
    leader = next(g for g in task.feature_groups(config) if g.name == "leader")
    obs = task.observe(probe, leader.features, config.box.size)[0]
    learned = agent.policy_directions(obs, target=target)
    gradient = probe.sdf1[0]
    to_placode = world.placode_positions[None, :, :] - pts[:, None, :]
    nearest = np.argmin(np.hypot(to_placode[..., 0], to_placode[..., 1]), axis=1)
    straight = unit(to_placode[np.arange(len(pts)), nearest])
    err_g = angle_deg(learned, gradient)
    err_s = angle_deg(learned, straight)
    wall = np.minimum(pts, config.box.size - pts).min(axis=1) < config.cells.diameter
    return {
        "direction_error_deg": float(err_g.mean()),
        "direction_error_interior_deg": float(err_g[~wall].mean()),
        "direction_error_near_wall_deg": float(err_g[wall].mean()),
        "direction_error_straight_deg": float(err_s.mean()),
        "direction_error_straight_interior_deg": float(err_s[~wall].mean()),
        "direction_error_straight_near_wall_deg": float(err_s[wall].mean()),
        "gradient_vs_straight_deg": float(angle_deg(gradient, straight).mean()),
        "grid_points": pts,
        "learned_directions": learned,
        "gradient_directions": gradient,
    }


def _arrivals(res: SimulationResult) -> list[int | None]:
    """One number per episode: the mean arrival step over its NC cells (None if none arrived)."""
    out: list[int | None] = []
    for steps in res.arrival_steps:
        got = [s for s in steps if s is not None]
        out.append(round(float(np.mean(got))) if len(got) == len(steps) else None)
    return out


def arrival_comparison(
    config: Config,
    agents: dict[str, DDPG],
    episodes: int,
    seed: int,
    *,
    target: bool = False,
    progress: Any = None,
) -> dict[str, Any]:
    """Arrival steps of the learned policy and of the agent-based model from the same starts."""
    # Both policies on the same starts, stepped together as worlds of one batched world.
    learned, rule = simulate_cases(
        config,
        [
            Case(
                lambda w: LearnedPolicy(config, agents, target=target),
                episodes,
                seed,
                batch=256,
                progress=progress,
            ),
            Case(lambda w: GradientPolicy(w.w_local), episodes, seed, batch=256),
        ],
    )
    a, b = _arrivals(learned), _arrivals(rule)
    xa = np.array([s for s in a if s is not None], dtype=float)
    xb = np.array([s for s in b if s is not None], dtype=float)
    p = float(mannwhitneyu(xa, xb, alternative="two-sided").pvalue) if xa.size and xb.size else None
    mean_a = float(xa.mean()) if xa.size else None
    mean_b = float(xb.mean()) if xb.size else None
    return {
        "episodes": episodes,
        "seed": seed,
        "arrival_steps": a,
        "baseline_arrival_steps": b,
        "mean_arrival_steps": mean_a,
        "baseline_mean_arrival_steps": mean_b,
        "relative_difference": (mean_a / mean_b - 1.0) if mean_a and mean_b else None,
        "mannwhitney_p": p,
        "arrived_fraction": float(np.mean([s is not None for s in a])),
        "baseline_arrived_fraction": float(np.mean([s is not None for s in b])),
    }


def evaluate_agents(
    config: Config,
    agents: dict[str, DDPG],
    episodes: int,
    seed: int,
    *,
    target: bool = False,
    progress: Any = None,
) -> dict[str, Any]:
    """Direction errors (single-leader scenarios) and arrival statistics."""
    out: dict[str, Any] = {}
    if "leader" in agents and config.n_cells == 1:
        out.update(direction_errors(config, agents["leader"], target=target))
    out.update(arrival_comparison(config, agents, episodes, seed, target=target, progress=progress))
    return out


DIRECTION_ARRAYS = ("grid_points", "learned_directions", "gradient_directions")


def write_evaluation_tables(result: dict[str, Any], out: Path) -> None:
    """``arrivals.csv`` (one row per episode) and, when mapped, ``directions.csv`` (Fig. 4)."""
    from crestrl.io import atomic

    if "arrival_steps" in result:
        atomic.write_csv(
            out / "arrivals.csv",
            ["episode", "arrival_step", "baseline_arrival_step"],
            [
                (k, a, b)
                for k, (a, b) in enumerate(
                    zip(result["arrival_steps"], result["baseline_arrival_steps"], strict=True)
                )
            ],
        )
    if "grid_points" in result:
        rows = np.concatenate([result[k] for k in DIRECTION_ARRAYS], axis=1).tolist()
        atomic.write_csv(
            out / "directions.csv",
            ["x", "y", "learned_dx", "learned_dy", "gradient_dx", "gradient_dy"],
            rows,
        )


def write_evaluation_figures(
    result: dict[str, Any], out: Path, which: tuple[str, ...] = ("fig4", "figS1")
) -> list[Path]:
    """Fig. 4A/B (learned vs gradient directions) and Fig. S1 (arrival histograms) as PNGs."""
    from crestrl.drawing import figures

    written = []
    if "fig4" in which and "grid_points" in result:
        fig, axes = figures.new_figure(2)
        pts = np.asarray(result["grid_points"])
        figures.direction_map(
            axes[0],
            pts,
            np.asarray(result["learned_directions"]),
            f"learned (DDPG), error {result['direction_error_deg']:.2f} deg",
        )
        figures.direction_map(
            axes[1], pts, np.asarray(result["gradient_directions"]), "Sdf1 gradient (theory)"
        )
        for ax in axes:
            ax.set_xlim(0, 10)
            ax.set_ylim(0, 10)
        fig.tight_layout()
        written.append(figures.save_png(fig, out / "fig4_directions.png"))
    if "figS1" not in which:
        return written
    fig, axes = figures.new_figure(1, width=6.5)
    a = [s for s in result["arrival_steps"] if s is not None]
    b = [s for s in result["baseline_arrival_steps"] if s is not None]
    figures.arrival_histogram(axes[0], [("DDPG", a), ("agent-based model", b)])
    p = result["mannwhitney_p"]
    p_text = "n/a (no arrivals)" if p is None else f"{p:.3g}"
    axes[0].set_title(f"{result['episodes']} episodes, Mann-Whitney p = {p_text}")
    fig.tight_layout()
    written.append(figures.save_png(fig, out / "figS1_arrival_steps.png"))
    return written


QUICK_EVAL_SEED = 777  # starts of the in-training evaluations (crestrl evaluate uses its own)


def quick_evaluation(config: Config) -> Callable[[Trainer], dict[str, float]]:
    """The periodic evaluation of ``train.eval_every``: direction error (single cell) and the
    arrival statistics of ``train.eval_episodes`` fixed starts against the agent-based model."""

    def run(trainer: Trainer) -> dict[str, float]:
        target = config.train.use_target_actor
        out: dict[str, float] = {}
        if config.n_cells == 1 and "leader" in trainer.agents:
            de = direction_errors(config, trainer.agents["leader"], target=target)
            out["eval/direction_error_deg"] = de["direction_error_deg"]
        ar = arrival_comparison(
            config, trainer.agents, config.train.eval_episodes, QUICK_EVAL_SEED, target=target
        )
        for key in ("mean_arrival_steps", "baseline_mean_arrival_steps", "mannwhitney_p"):
            value = ar[key]
            out[f"eval/{key}"] = float("nan") if value is None else float(value)
        out["eval/arrived_fraction"] = ar["arrived_fraction"]
        return out

    return run
