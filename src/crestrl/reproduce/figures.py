"""The 3.2 and 3.3 figures of ``crestrl reproduce`` (Fig. 5, Fig. 6) as PNG files."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from crestrl.experiments.simulate import SimulationResult
from crestrl.reproduce.planning import START_KINDS
from crestrl.reproduce.stats import by_kind, column

__all__ = ["figure_5", "figure_6"]


def _snapshot(ax: Any, traj: Any, frame: int, title: str) -> None:
    from matplotlib.patches import Circle

    from crestrl.kinds import ARRIVED, KIND_COLOURS, PLACODE, REMOVED

    f = min(frame, traj.n_frames - 1)
    pos, st, kinds = traj.positions[f], traj.states[f], traj.kinds
    for i in range(len(kinds)):
        if st[i] == REMOVED:
            continue
        face = KIND_COLOURS[int(kinds[i])]
        circle = Circle(
            pos[i],
            traj.diameters[i] / 2,
            facecolor=face,
            edgecolor="black" if st[i] == ARRIVED and kinds[i] != PLACODE else face,
            alpha=0.55 if st[i] == ARRIVED and kinds[i] != PLACODE else 0.95,
            lw=0.8,
        )
        ax.add_patch(circle)
    ax.set_xlim(0, traj.box)
    ax.set_ylim(0, traj.box)
    ax.set_aspect("equal")
    ax.set_xticks([])
    ax.set_yticks([])
    ax.set_title(f"{title}, step {int(traj.steps[f])}", fontsize=9)


def _pyplot() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(fig: Any, path: Path) -> None:
    from crestrl.drawing.figures import save_png

    fig.tight_layout()
    save_png(fig, path)


def figure_5(
    results: dict[str, SimulationResult], rows: list[dict[str, Any]], configs: Any, d: Path
) -> None:
    """Fig. 5 (3.2, CIL against CoA): the metrics over time and snapshots, written into ``d``."""
    plt = _pyplot()
    pol = "learned" if "cil/learned" in results else "rule"
    fig, axes = plt.subplots(2, 3, figsize=(10, 6.8))
    for r, case in enumerate(("cil", "coa")):
        traj = results[f"{case}/{pol}"].episodes[0].trajectory
        name = "CIL only" if case == "cil" else "CIL + CoA"
        for c, frame in enumerate((0, 60, 150)):
            _snapshot(axes[r][c], traj, frame, f"{name} ({pol})")
    _save(fig, d / "fig5_snapshots.png")
    fig, axes = plt.subplots(1, 3, figsize=(12, 3.8))
    for i, (key, label) in enumerate(
        (
            ("steps_to_90pct", "steps until 90 % arrived"),
            ("nearest_neighbour_distance", "nearest-neighbour distance, steps 50-150"),
            ("clusters", "contact clusters, steps 50-150"),
        )
    ):
        data, labels = [], []
        for p in ("learned", "rule"):
            for case in ("cil", "coa"):
                vals = [
                    v
                    for v in column(
                        [r for r in rows if r["case"] == case and r["policy"] == p], key
                    )
                    if math.isfinite(v)
                ]
                if vals:
                    data.append(vals)
                    labels.append(f"{case.upper()}\n{p}")
        axes[i].boxplot(data)
        axes[i].set_xticks(range(1, len(labels) + 1), labels, fontsize=8)
        axes[i].set_title(label, fontsize=9)
    _save(fig, d / "fig5_metrics.png")


def figure_6(
    results: dict[str, SimulationResult], rows: list[dict[str, Any]], configs: Any, d: Path
) -> None:
    """Fig. 6 (3.3, leaders and followers): metrics over time and snapshots, written into ``d``."""
    plt = _pyplot()
    pol = "learned" if "paper/mixed/learned" in results else "rule"
    fig, axes = plt.subplots(2, 4, figsize=(12, 6.6))
    for r, rule in enumerate(("paper", "leader_c3a")):
        traj = results[f"{rule}/mixed/{pol}"].episodes[0].trajectory
        assert traj is not None
        name = "paper rule" if rule == "paper" else "leader C3a"
        last = traj.n_frames - 1
        for c, frame in enumerate((0, 100, 500, last)):
            _snapshot(axes[r][c], traj, frame, f"{name} ({pol})")
    _save(fig, d / "fig6_snapshots.png")
    fig, axes = plt.subplots(1, 4, figsize=(14, 3.8))
    kinds = list(START_KINDS)
    x = np.arange(len(kinds))
    series = [(p, r) for p in ("learned", "rule") for r in ("paper", "leader_c3a")]
    width = 0.8 / len(series)
    for i, (key, label) in enumerate(
        (
            ("leader_front_index", "leader-front index"),
            ("follower_clusters_at_500", "follower clusters at step 500"),
            ("leaders_all_arrived", "all leaders arrived (fraction)"),
            ("all_arrived", "all NC cells arrived (fraction)"),
        )
    ):
        for j, (p, rule) in enumerate(series):
            sel = [r for r in rows if r["policy"] == p and r["rule"] == rule]
            if not sel:
                continue
            vals = by_kind(sel, key, START_KINDS)
            axes[i].bar(x + j * width, [vals[k] for k in kinds], width, label=f"{p}, {rule}")
        axes[i].set_xticks(x + 0.4 - width / 2, kinds, fontsize=7, rotation=20)
        axes[i].set_title(label, fontsize=9)
    axes[0].legend(fontsize=7)
    _save(fig, d / "fig6_metrics.png")
