"""The 3.2 and 3.3 figures of ``crestrl reproduce`` (Fig. 5, Fig. 6) as PNG files."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from crestrl.experiments.simulate import SimulationResult
from crestrl.reproduce.planning import START_KINDS
from crestrl.reproduce.stats import by_kind, column

__all__ = ["BUDGET_MEASURES", "Series", "budget_figure", "budget_series", "figure_5", "figure_6"]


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


#: The number of each learned collective claim that the budget figure follows:
#: (claim, key in its numbers, axis label).
BUDGET_MEASURES: tuple[tuple[str, str, str], ...] = (
    ("3.2-slower", "never_reached_90pct_coa", "CoA episodes never at 90 % (of 50)"),
    ("3.2-slower", "median_ratio", "median steps to 90 %, CoA / CIL"),
    ("3.2-cluster", "relative_drop", "nearest-neighbour distance drop with CoA"),
    ("3.3-lead", "arrived_fraction_with_without", "followers arrived, with leaders"),
    ("3.3-group", "nc_clusters_at_500", "NC clusters at step 500"),
    ("3.3-leaders-arrive", "fraction", "episodes with every leader arrived"),
    ("3.3-all-arrive", "fraction", "episodes with every cell arrived"),
)


def _measure(numbers: dict[str, Any], key: str) -> float:
    v = numbers.get(key)
    if isinstance(v, list | tuple):  # (with, without): the first
        v = v[0] if v else None
    return float(v) if isinstance(v, int | float) and v is not None else math.nan


#: One setting's series of :func:`budget_series`: the first seed at each budget multiple, every
#: training seed at 1x, and each control run set.
Series = tuple[list[float], list[float], list[float]]


def budget_series(
    claims: Any, scales: Any, controls: Any = ()
) -> dict[tuple[str, str], dict[str, Series]]:
    """For each measure of :data:`BUDGET_MEASURES` and each policy setting: its value for the
    first seed at every multiple of ``scales`` (NaN where it was not measured), the values
    of every training seed at 1x, and the value of each control run set (``controls``, e.g.
    ``paperfields``). ``claims``: :class:`crestrl.reproduce.report.Claim` objects with
    ``train`` labels ``seed{i}``, ``budget{m}x`` and the controls'."""
    out: dict[tuple[str, str], dict[str, Series]] = {}
    for cid, key, _ in BUDGET_MEASURES:
        mine = [c for c in claims if c.id == cid and c.train]
        series = {}
        for policy in dict.fromkeys(c.policy for c in mine):
            at = {c.train: _measure(c.numbers, key) for c in mine if c.policy == policy}
            line = [at.get("seed0" if m == 1 else f"budget{m}x", math.nan) for m in scales]
            seeds = [v for t, v in sorted(at.items()) if t.startswith("seed")]
            series[policy] = (line, seeds, [at.get(c, math.nan) for c in controls])
        out[(cid, key)] = series
    return out


def budget_figure(claims: Any, scales: Any, path: Path, controls: Any = ()) -> None:
    """Each learned collective measure against the training budget (:func:`budget_series`):
    the first seed at every multiple (a line), every training seed at 1x (crosses), each
    control at 1x (an open square), one colour per policy setting."""
    plt = _pyplot()
    data = budget_series(claims, scales, controls)
    fig, grid = plt.subplots(2, 4, figsize=(12, 6.4))
    axes = list(grid.flat)
    handles: dict[str, Any] = {}
    policies = list(dict.fromkeys(p for series in data.values() for p in series))
    for ax, (cid, key, label) in zip(axes, BUDGET_MEASURES, strict=False):
        for policy, (line, seeds, ctrl) in data[(cid, key)].items():
            colour = f"C{policies.index(policy)}"
            (h,) = ax.plot(list(scales), line, "-o", color=colour, markersize=4)
            handles.setdefault(policy, h)
            ax.scatter([1] * len(seeds), seeds, color=colour, s=14, alpha=0.6, marker="x")
            ax.scatter(
                [1] * len(ctrl), ctrl, s=40, marker="s", facecolors="none", edgecolors=colour
            )
        ax.set_xlim(0.8, max(scales) * 1.25)
        ax.set_xscale("log", base=2)
        ax.set_xticks(list(scales), [f"{m}x" for m in scales], fontsize=7)
        ax.set_title(f"{cid}: {label}", fontsize=8)
        ax.tick_params(labelsize=7)
    legend = axes[len(BUDGET_MEASURES)]
    legend.axis("off")
    if handles:
        legend.legend(handles.values(), handles.keys(), fontsize=7, loc="center", frameon=False)
    _save(fig, path)
