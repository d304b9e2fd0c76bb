"""Each claim of the paper as a pure function of per-episode rows, returning a :class:`Verdict`.

A row is a dict as written to the CSV files beside each figure (``episode``, ``kind``, and the
metrics of :mod:`crestrl.metrics`). A verdict holds True or False when the rows decide the
claim, and None when there are too few of them to decide it (fewer than
:data:`MIN_SAMPLES` episodes, pairs or grid points: below 7 pairs a one-sided signed-rank test
cannot reach p < 0.01 whatever the data). docs/model/measured.md 2.17 ("How the claims are
decided") states each test and margin.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from crestrl.reproduce.stats import (
    column,
    finite,
    fmt,
    mann_whitney,
    mean_ci,
    nanmax,
    nanmean,
    nanmedian,
    paired,
    paired_wilcoxon,
    rank_biserial,
    sign_counts,
    tost_paired,
)

__all__ = [
    "ALL_ARRIVE_AT_LEAST",
    "ALL_ARRIVE_SPREAD",
    "ARRIVE_32_WITHIN",
    "CLUSTER_DROP",
    "EFFECT_ALPHA",
    "GROUP_MAX_AT_100",
    "GROUP_MAX_AT_500",
    "LEADERS_ARRIVE_AT_LEAST",
    "MIN_SAMPLES",
    "SLOWER_RATIO",
    "STATEMENTS",
    "Verdict",
    "across_seeds",
    "all_arrive",
    "arrival_equivalent",
    "arrival_paper",
    "arrive_32",
    "cluster_with_coa",
    "directions",
    "group_early",
    "leaders_arrive",
    "leaders_guide",
    "slower_with_coa",
]

Row = Mapping[str, Any]

#: Fewer episodes, pairs or grid points than this leave a claim undecided (None).
MIN_SAMPLES = 7
#: Level of the one-sided paired tests of an effect (3.2, 3.3).
EFFECT_ALPHA = 0.01
#: Level of the paper's Mann-Whitney test and of the equivalence test (3.1).
ALPHA = 0.05
#: 3.1: learned directions count as the gradient's when the 95 % CI of the mean error is below.
DIRECTION_LIMIT_DEG = 5.0
#: 3.1: the equivalence margin, a fraction of the agent-based mean arrival step.
EQUIVALENCE_MARGIN = 0.01
#: 3.1: the paper's test also asks the means to be this close (relative) ...
MEANS_WITHIN = 0.03
#: ... and this fraction of the learned episodes to arrive.
ARRIVED_AT_LEAST = 0.99
#: 3.2: "more slowly" asks the median CoA / no-CoA ratio of steps to 90 % to be at least this.
SLOWER_RATIO = 1.02
#: 3.2: "cluster" asks the nearest-neighbour distance to be at least this much smaller.
CLUSTER_DROP = 0.08
#: 3.2: "both reach the placode": every episode reaches 90 % arrived within this many steps.
ARRIVE_32_WITHIN = 1500
#: 3.3: "group early" allows at most this many clusters of all NC cells at step 100 ...
GROUP_MAX_AT_100 = 4.0
#: ... and at most this many at step 500 (docs/model/open-choices.md 2.19 derives both).
GROUP_MAX_AT_500 = 3.0
#: 3.3: "the leaders reach the placodes": every leader arrives in this fraction of episodes.
LEADERS_ARRIVE_AT_LEAST = 0.95
#: 3.3: "all NC cells reach the placodes": every cell arrives in this fraction of episodes ...
ALL_ARRIVE_AT_LEAST = 0.9
#: ... and the fraction of each kind of start lies within this of the others.
ALL_ARRIVE_SPREAD = 0.1


@dataclass(frozen=True)
class Verdict:
    """What the rows say about one claim: ``holds`` (None: too little data), the numbers
    behind it, the test that decided it, and a one-line summary for the report."""

    claim: str
    holds: bool | None
    numbers: Mapping[str, Any]
    test: str
    summary: str


#: claim id -> (paper section, the claim in words).
STATEMENTS: dict[str, tuple[str, str]] = {
    "3.1-directions": (
        "3.1 (Fig. 4)",
        "The learned force directions point to the placode, close to the Sdf1 gradient.",
    ),
    "3.1-arrival": (
        "3.1 (Fig. S1)",
        "Steps to reach the placode do not differ between DDPG and the agent-based model "
        "(paper: 158.87 vs 160.03, Mann-Whitney p = 0.148).",
    ),
    "3.1-arrival-paired": (
        "3.1 (Fig. S1)",
        "From the same starts, DDPG reaches the placode in as many steps as the agent-based "
        "model, within 1 % of its mean.",
    ),
    "3.2-slower": ("3.2 (Fig. 5)", "With co-attraction the leaders migrate more slowly."),
    "3.2-cluster": ("3.2 (Fig. 5)", "With co-attraction the leaders cluster."),
    "3.2-arrive": ("3.2 (Fig. 5)", "The leaders reach the placode in both cases."),
    "3.3-lead": (
        "3.3 (Fig. 6)",
        "The leaders act as trailblazers: they guide the followers to the placodes.",
    ),
    "3.3-group": ("3.3 (Fig. 6)", "Leaders and followers group early."),
    "3.3-leaders-arrive": ("3.3 (Fig. 6)", "The leaders reach the placodes."),
    "3.3-all-arrive": (
        "3.3 (Fig. 6, Videos S3-S7)",
        "All NC cells reach the placodes, whatever the initial distribution.",
    ),
}


def _too_few(claim: str, test: str, n: int, what: str) -> Verdict:
    return Verdict(claim, None, {"n": n}, test, f"{n} {what}: too few to decide")


def _kinds(rows: Sequence[Row]) -> list[str]:
    return list(dict.fromkeys(str(r["kind"]) for r in rows))


def _by_kind(rows: Sequence[Row], key: str) -> dict[str, float]:
    return {k: nanmean(column([r for r in rows if r["kind"] == k], key)) for k in _kinds(rows)}


# ---------------------------------------------------------------------------- 3.1


def directions(points: Sequence[Row]) -> Verdict:
    """3.1 Fig. 4: ``error_deg`` per grid point, the angle between the learned direction and
    the Sdf1 gradient. Holds when the upper end of the 95 % t interval of the mean is below
    :data:`DIRECTION_LIMIT_DEG`."""
    test = (
        f"mean absolute angle to the gradient over the grid points, upper end of its 95 % CI "
        f"< {DIRECTION_LIMIT_DEG:g} deg"
    )
    e = finite(column(points, "error_deg"))
    ci = mean_ci(e)
    if e.size < MIN_SAMPLES or ci is None:
        return _too_few("3.1-directions", test, int(e.size), "grid points")
    m, lo, hi = ci
    return Verdict(
        "3.1-directions",
        bool(hi < DIRECTION_LIMIT_DEG),
        {"direction_error_deg": m, "ci95": (lo, hi), "points": int(e.size)},
        test,
        f"{m:.2f} deg (95 % CI {lo:.2f}-{hi:.2f}, {e.size} points)",
    )


def _arrival_columns(rows: Sequence[Row]) -> tuple[np.ndarray, np.ndarray, float]:
    learned, rule = finite(column(rows, "learned")), finite(column(rows, "rule"))
    arrived = learned.size / len(rows) if rows else math.nan
    return learned, rule, arrived


def arrival_paper(starts: Sequence[Row]) -> Verdict:
    """3.1 Fig. S1, the paper's test: per start ``learned`` and ``rule`` arrival steps (None:
    never arrived). Two-sided Mann-Whitney p > 0.05, means within :data:`MEANS_WITHIN`, and
    at least :data:`ARRIVED_AT_LEAST` of the learned episodes arrive."""
    test = (
        f"{len(starts)} shared starts: two-sided Mann-Whitney p > {ALPHA:g}, means within "
        f"{MEANS_WITHIN:.0%}, arrived >= {ARRIVED_AT_LEAST:g}"
    )
    a, b, arrived = _arrival_columns(starts)
    if a.size < MIN_SAMPLES or b.size < MIN_SAMPLES:
        return _too_few("3.1-arrival", test, int(min(a.size, b.size)), "arrivals")
    m, mb = float(a.mean()), float(b.mean())
    rel = m / mb - 1.0
    p = mann_whitney(a, b, "two-sided")
    holds = abs(rel) < MEANS_WITHIN and p is not None and p > ALPHA and arrived >= ARRIVED_AT_LEAST
    return Verdict(
        "3.1-arrival",
        bool(holds),
        {
            "mean_arrival_steps": m,
            "baseline_mean_arrival_steps": mb,
            "relative_difference": rel,
            "mannwhitney_p": p,
            "arrived_fraction": arrived,
        },
        test,
        f"{m:.2f} vs {mb:.2f} steps ({rel:+.2%}), p = {fmt(p)}, arrived {arrived:.4f}",
    )


def arrival_equivalent(starts: Sequence[Row]) -> Verdict:
    """3.1 Fig. S1, paired: the starts where both arrived give differences learned - rule.
    Holds when the two one-sided t tests put the mean difference inside +-margin
    (:data:`EQUIVALENCE_MARGIN` of the agent-based mean) at p < 0.05 and at least
    :data:`ARRIVED_AT_LEAST` of the learned episodes arrive."""
    both = [r for r in starts if r.get("learned") is not None and r.get("rule") is not None]
    d = np.array(column(both, "learned")) - np.array(column(both, "rule"))
    _, rule, arrived = _arrival_columns(starts)
    test = (
        f"paired differences learned - rule over the shared starts: two one-sided t tests "
        f"(TOST) p < {ALPHA:g} for a margin of {EQUIVALENCE_MARGIN:.0%} of the agent-based "
        f"mean; arrived >= {ARRIVED_AT_LEAST:g}"
    )
    ci = mean_ci(d)
    if d.size < MIN_SAMPLES or ci is None:
        return _too_few("3.1-arrival-paired", test, int(d.size), "paired starts")
    margin = EQUIVALENCE_MARGIN * float(rule.mean())
    p = tost_paired(d, margin)
    slower, faster = sign_counts(d)
    mean, lo, hi = ci
    return Verdict(
        "3.1-arrival-paired",
        bool(p is not None and p < ALPHA and arrived >= ARRIVED_AT_LEAST),
        {
            "pairs": int(d.size),
            "mean_difference": mean,
            "ci95": (lo, hi),
            "margin": margin,
            "tost_p": p,
            "learned_slower": slower,
            "learned_faster": faster,
            "wilcoxon_p_two_sided": paired_wilcoxon(d, np.zeros_like(d), "two-sided"),
            "arrived_fraction": arrived,
        },
        test,
        f"mean difference {mean:+.3f} steps (95 % CI {lo:+.3f} to {hi:+.3f}), margin "
        f"+-{margin:.2f}, TOST p = {fmt(p)}; slower in {slower}, faster in {faster} of "
        f"{d.size}",
    )


# ---------------------------------------------------------------------------- 3.2


def _censored(rows: Sequence[Row], cap: float) -> list[dict[str, Any]]:
    """Rows with ``steps_to_90pct`` where an episode that never reached 90 % counts as cap."""
    out = []
    for r in rows:
        t = r.get("steps_to_90pct")
        out.append({"episode": r["episode"], "t": cap if t is None or math.isnan(t) else t})
    return out


def slower_with_coa(cil: Sequence[Row], coa: Sequence[Row], max_steps: int) -> Verdict:
    """3.2: steps until 90 % arrived, paired by episode, an episode that never got there
    counting as ``max_steps + 1``; holds when CoA is slower by a one-sided paired Wilcoxon
    p < 0.01 and the median CoA / CIL ratio is at least 1.02 (:data:`SLOWER_RATIO`)."""
    cap = float(max_steps + 1)
    t_coa, t_cil = paired(_censored(coa, cap), _censored(cil, cap), "t", ("episode",))
    n = int(t_coa.size)
    test = (
        f"{n} paired episodes: steps until 90 % arrived (never: cap + 1), one-sided paired "
        f"Wilcoxon p < {EFFECT_ALPHA:g} and median CoA/CIL ratio >= {SLOWER_RATIO:g}"
    )
    if n < MIN_SAMPLES:
        return _too_few("3.2-slower", test, n, "paired episodes")
    ratio = nanmedian(t_coa / t_cil)
    p = paired_wilcoxon(t_coa, t_cil, "greater")
    never_cil = int(np.isnan(column(cil, "steps_to_90pct")).sum())
    never_coa = int(np.isnan(column(coa, "steps_to_90pct")).sum())
    return Verdict(
        "3.2-slower",
        bool(p is not None and p < EFFECT_ALPHA and ratio >= SLOWER_RATIO),
        {
            "median_steps_to_90pct_cil": float(np.median(t_cil)),
            "median_steps_to_90pct_coa": float(np.median(t_coa)),
            "never_reached_90pct_cil": never_cil,
            "never_reached_90pct_coa": never_coa,
            "median_ratio": ratio,
            "wilcoxon_p": p,
            "rank_biserial": rank_biserial(t_coa, t_cil),
            "mannwhitney_p_unpaired": mann_whitney(
                column(coa, "steps_to_90pct"), column(cil, "steps_to_90pct"), "greater"
            ),
        },
        test,
        f"median {np.median(t_coa):.0f} vs {np.median(t_cil):.0f} steps, ratio {ratio:.3f}, "
        f"p = {fmt(p)}; never 90 %: {never_coa} vs {never_cil}",
    )


def cluster_with_coa(cil: Sequence[Row], coa: Sequence[Row]) -> Verdict:
    """3.2: mean nearest-neighbour distance over steps 50-150, paired by episode; holds when
    it is at least 8 % smaller with CoA (:data:`CLUSTER_DROP`) by a one-sided paired Wilcoxon
    p < 0.01."""
    nn_coa, nn_cil = paired(coa, cil, "nearest_neighbour_distance", ("episode",))
    n = int(nn_coa.size)
    test = (
        f"mean nearest-neighbour distance over steps 50-150 at least {CLUSTER_DROP * 100:g} % "
        "smaller with CoA, "
        f"one-sided paired Wilcoxon p < {EFFECT_ALPHA:g}"
    )
    if n < MIN_SAMPLES:
        return _too_few("3.2-cluster", test, n, "paired episodes")
    drop = 1.0 - float(nn_coa.mean()) / float(nn_cil.mean())
    p = paired_wilcoxon(nn_coa, nn_cil, "less")
    clusters = (nanmean(column(cil, "clusters")), nanmean(column(coa, "clusters")))
    rg = (nanmean(column(cil, "radius_of_gyration")), nanmean(column(coa, "radius_of_gyration")))
    return Verdict(
        "3.2-cluster",
        bool(p is not None and p < EFFECT_ALPHA and drop >= CLUSTER_DROP),
        {
            "nn_distance_cil": float(nn_cil.mean()),
            "nn_distance_coa": float(nn_coa.mean()),
            "relative_drop": drop,
            "wilcoxon_p": p,
            "rank_biserial": rank_biserial(nn_cil, nn_coa),
            "clusters_cil_coa": clusters,
            "radius_of_gyration_cil_coa": rg,
        },
        test,
        f"{nn_coa.mean():.3f} vs {nn_cil.mean():.3f} ({drop:+.1%} smaller), p = {fmt(p)}; "
        f"clusters {clusters[1]:.2f} vs {clusters[0]:.2f}",
    )


def arrive_32(cil: Sequence[Row], coa: Sequence[Row], within: int = ARRIVE_32_WITHIN) -> Verdict:
    """3.2: holds when every episode of both cases reached 90 % arrived within ``within``."""
    t = np.array(column([*cil, *coa], "steps_to_90pct"), dtype=float)
    test = f"every episode reaches 90 % arrived within {within:,} steps"
    if t.size < MIN_SAMPLES:
        return _too_few("3.2-arrive", test, int(t.size), "episodes")
    missing = int(np.isnan(t).sum())
    slowest = nanmax(t)
    return Verdict(
        "3.2-arrive",
        bool(missing == 0 and slowest <= within),
        {"max_steps_to_90pct": slowest, "episodes_not_reaching_90pct": missing},
        test,
        f"slowest {fmt(slowest)} steps; {missing} of {t.size} never reached 90 %",
    )


# ---------------------------------------------------------------------------- 3.3


def leaders_guide(with_leaders: Sequence[Row], without_leaders: Sequence[Row]) -> Verdict:
    """3.3, causal: the same starts (``kind``, ``episode``) run with the leaders and with the
    leaders removed before step 0. Holds when the followers' ``follower_distance_closed`` and
    ``follower_arrived_fraction`` (both measured at ``progress_step``, where given) are both
    larger with leaders, one-sided paired Wilcoxon
    p < 0.01 each. The leader-front index is reported as a description only."""
    by = ("kind", "episode")
    closed_w, closed_wo = paired(with_leaders, without_leaders, "follower_distance_closed", by)
    arr_w, arr_wo = paired(with_leaders, without_leaders, "follower_arrived_fraction", by)
    n = int(min(closed_w.size, arr_w.size))
    at = finite(column([*with_leaders, *without_leaders], "progress_step"))
    when = f" by step {int(at.max())}" if at.size else ""
    test = (
        f"{n} shared starts with and without leaders: followers' distance closed and fraction "
        f"arrived{when} larger with leaders, one-sided paired Wilcoxon p < {EFFECT_ALPHA:g} each"
    )
    if n < MIN_SAMPLES:
        return _too_few("3.3-lead", test, n, "paired starts")
    p_closed = paired_wilcoxon(closed_w, closed_wo, "greater")
    p_arr = paired_wilcoxon(arr_w, arr_wo, "greater")
    holds = p_closed is not None and p_closed < EFFECT_ALPHA
    holds = holds and p_arr is not None and p_arr < EFFECT_ALPHA
    lfi = _by_kind(with_leaders, "leader_front_index")
    return Verdict(
        "3.3-lead",
        bool(holds),
        {
            "pairs": n,
            "distance_closed_with_without": (float(closed_w.mean()), float(closed_wo.mean())),
            "distance_closed_wilcoxon_p": p_closed,
            "distance_closed_rank_biserial": rank_biserial(closed_w, closed_wo),
            "arrived_fraction_with_without": (float(arr_w.mean()), float(arr_wo.mean())),
            "arrived_fraction_wilcoxon_p": p_arr,
            "arrived_fraction_rank_biserial": rank_biserial(arr_w, arr_wo),
            "leader_front_index_by_kind": lfi,
        },
        test,
        f"distance closed {closed_w.mean():.2f} vs {closed_wo.mean():.2f} (p = {fmt(p_closed)},"
        f" r = {fmt(rank_biserial(closed_w, closed_wo), '.2f')}), arrived "
        f"{arr_w.mean():.2f} vs {arr_wo.mean():.2f} (p = {fmt(p_arr)}); leader-front index "
        f"{nanmean(list(lfi.values())):.2f}",
    )


def group_early(
    rows: Sequence[Row],
    contact_factor: float,
    *,
    max_at_100: float = GROUP_MAX_AT_100,
    max_at_500: float = GROUP_MAX_AT_500,
) -> Verdict:
    """3.3: clusters of all NC cells (``nc_clusters_at_100`` / ``_500``), mean over episodes,
    at most ``max_at_100`` at step 100 and at most ``max_at_500`` at step 500 (Fig. 6B: one
    leader and one follower group, and a straggler of each early;
    docs/model/open-choices.md 2.19)."""
    test = (
        f"clusters of all NC cells (contact within {contact_factor} diameters) at most "
        f"{max_at_100:g} at step 100 and at most {max_at_500:g} at step 500, mean over episodes"
    )
    c100 = finite(column(rows, "nc_clusters_at_100"))
    c500 = finite(column(rows, "nc_clusters_at_500"))
    n = int(min(c100.size, c500.size))
    if n < MIN_SAMPLES:
        return _too_few("3.3-group", test, n, "episodes")
    m100, m500 = float(c100.mean()), float(c500.mean())
    return Verdict(
        "3.3-group",
        bool(m100 <= max_at_100 and m500 <= max_at_500),
        {
            "nc_clusters_at_100": m100,
            "nc_clusters_at_500": m500,
            "by_kind_at_100": _by_kind(rows, "nc_clusters_at_100"),
            "by_kind_at_500": _by_kind(rows, "nc_clusters_at_500"),
            "follower_clusters_at_100": nanmean(column(rows, "follower_clusters_at_100")),
            "follower_clusters_at_500": nanmean(column(rows, "follower_clusters_at_500")),
        },
        test,
        f"{m100:.2f} at step 100, {m500:.2f} at step 500",
    )


def _fraction_text(frac: float, kinds: Mapping[str, float]) -> str:
    return f"{frac:.2f} of episodes (" + ", ".join(f"{k} {v:.2f}" for k, v in kinds.items()) + ")"


def leaders_arrive(rows: Sequence[Row], max_steps: int) -> Verdict:
    """3.3: every leader arrives within ``max_steps`` in at least 95 % of the episodes
    (:data:`LEADERS_ARRIVE_AT_LEAST`)."""
    test = (
        f"all leaders arrive within {max_steps} steps in >= {LEADERS_ARRIVE_AT_LEAST * 100:g} "
        "% of episodes"
    )
    v = finite(column(rows, "leaders_all_arrived"))
    if v.size < MIN_SAMPLES:
        return _too_few("3.3-leaders-arrive", test, int(v.size), "episodes")
    frac = float(v.mean())
    kinds = _by_kind(rows, "leaders_all_arrived")
    return Verdict(
        "3.3-leaders-arrive",
        bool(frac >= LEADERS_ARRIVE_AT_LEAST),
        {"fraction": frac, "by_kind": kinds},
        test,
        _fraction_text(frac, kinds),
    )


def all_arrive(rows: Sequence[Row], max_steps: int) -> Verdict:
    """3.3: every NC cell arrives in at least 90 % of the episodes
    (:data:`ALL_ARRIVE_AT_LEAST`), and the fraction of each kind of start lies within 0.1 of
    the others (:data:`ALL_ARRIVE_SPREAD`)."""
    test = (
        f"all NC cells arrive within {max_steps} steps in >= {ALL_ARRIVE_AT_LEAST * 100:g} % "
        f"of episodes, the fraction of each kind of start within {ALL_ARRIVE_SPREAD:g} of the "
        "others"
    )
    v = finite(column(rows, "all_arrived"))
    if v.size < MIN_SAMPLES:
        return _too_few("3.3-all-arrive", test, int(v.size), "episodes")
    frac = float(v.mean())
    kinds = _by_kind(rows, "all_arrived")
    spread = float(np.ptp(list(kinds.values())))
    return Verdict(
        "3.3-all-arrive",
        bool(frac >= ALL_ARRIVE_AT_LEAST and spread <= ALL_ARRIVE_SPREAD),
        {"fraction": frac, "by_kind": kinds, "spread": spread},
        test,
        _fraction_text(frac, kinds),
    )


# ---------------------------------------------------------------------------- seeds


def across_seeds(verdicts: Sequence[Verdict]) -> Verdict:
    """One claim over the K training seeds that each decided it: holds when it holds for
    every seed, fails when it fails for any, and is undecided (None) otherwise (no seed
    failed but some, or all, had too little data)."""
    if not verdicts:
        raise ValueError("across_seeds needs the verdict of at least one seed")
    ids = {v.claim for v in verdicts}
    if len(ids) != 1:
        raise ValueError(f"across_seeds got verdicts of several claims: {sorted(ids)}")
    k = len(verdicts)
    held = sum(v.holds is True for v in verdicts)
    failed = sum(v.holds is False for v in verdicts)
    undecided = k - held - failed
    holds = False if failed > 0 else (True if held == k else None)
    first = verdicts[0]
    tail = []
    if failed:
        tail.append(f"fails for {failed}")
    if undecided:
        tail.append(f"{undecided} undecided")
    summary = f"holds for {held} of {k} seed{'s' if k != 1 else ''}"
    summary += (" (" + ", ".join(tail) + ")" if tail else "") + f"; first seed: {first.summary}"
    return Verdict(
        first.claim,
        holds,
        {
            "seeds": k,
            "held": held,
            "failed": failed,
            "undecided": undecided,
            "by_seed": [v.holds for v in verdicts],
            "numbers_by_seed": [dict(v.numbers) for v in verdicts],
        },
        f"{first.test}; holds only when it holds for every one of {k} training seeds",
        summary,
    )
