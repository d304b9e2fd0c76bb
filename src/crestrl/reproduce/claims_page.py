"""The page "Where the paper's claims hold", written from kept maps (``crestrl map --page``).

For each agent-based claim of 3.2 and 3.3 the page gives, in one table, the share of the
mapped space where it holds under the paper's follower rule (points of the map where the
report's claim function says it holds, with how many points decided it and how many of the
map's points are done), the open choices that influence its measures most (sensitivity
indices with their 95 % intervals, or why there are none yet) and its phase diagram; then the
decision: whether a point holds every agent-based claim, and if none does, the closest one
(:func:`closest_points`: fewest claims not holding, then the smallest summed shortfall,
:func:`shortfall`).

Everything on the page is computed from the maps' directories (their ``map.json`` and the
``point.json`` / ``episodes.csv`` of each finished point), so it cannot drift from them: a
test writes the page again from the kept maps and compares. A file ``chain_arrival.json`` in
the page's folder (``benchmarks/chain_arrival.py --out``) adds what arrival within a distance
changes in the report's agent-based 3.3 verdicts.
"""

from __future__ import annotations

import json
import math
import os
import tomllib
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from crestrl.errors import CrestrlError
from crestrl.io import atomic
from crestrl.reproduce import claims as cl
from crestrl.reproduce.mapping import (
    CLAIM_MEASURES,
    CLAIMS,
    MIN_SENSITIVITY_POINTS,
    MapSpec,
    Point,
    finished_points,
    map_sensitivity,
    phase_diagram,
    point_row,
    ranked_axes,
    read_map,
)

__all__ = [
    "ARRIVAL_FILE",
    "PAGE_MARK",
    "MapView",
    "closest_points",
    "load_map",
    "page_text",
    "redecide",
    "shortfall",
    "write_page",
]

#: The first line of a page this module writes; a file without it is not replaced.
PAGE_MARK = "<!-- written by `crestrl map --page`; do not edit: run it again -->"
#: The measurements of arrival within a distance, in the page's folder (optional).
ARRIVAL_FILE = "chain_arrival.json"

#: The claims of each study, in the report's order.
STUDY_CLAIMS = {"3.2": CLAIMS[:3], "3.3": CLAIMS[3:]}
#: How many influential choices a claim's cell names.
TOP = 3
#: The thresholds of early grouping the page maps (clusters of all NC cells at step 100 and
#: at step 500, mean over episodes); the claim's own are 4 and 3 (Fig. 6B: one leader and one
#: follower group with a straggler each), the strict reading without stragglers 2 and 2.
GROUP_AT_100 = (2.0, 3.0, 4.0, 5.0, 6.0, 8.0)
GROUP_AT_500 = (2.0, 3.0, 4.0, 6.0)


@dataclass(frozen=True)
class MapView:
    """One kept map as the page reads it: its directory and spec, its finished points with
    their records and ``map.csv`` rows, its sensitivity rows and the study it decides."""

    directory: Path
    spec: MapSpec
    points: list[Point]
    infos: dict[str, dict[str, Any]]
    rows: list[dict[str, Any]]
    sens: list[dict[str, Any]]
    study: str  # "3.2" or "3.3"
    name: str
    confirmed: int = 0  # points confirmed on the paper's fields (``--confirm``)
    #: Their ``map.csv``-style rows (the verdicts on the paper's fields).
    confirmed_rows: tuple[dict[str, Any], ...] = ()

    @property
    def rule(self) -> str:
        """The follower rule of the map's base config, in words."""
        c3a = tomllib.loads(self.spec.base_toml).get("c3a", {})
        if c3a.get("follower_sources", "all") == "all":
            return "the paper's follower rule"
        return "followers sense leader C3a (an option outside the paper)"

    @property
    def fields(self) -> str:
        """The C3a fields its points ran on."""
        return ", ".join(sorted({str(r.get("fields")) for r in self.rows}))


def load_map(directory: Path) -> MapView:
    """The finished points of the map in ``directory`` (it may be unfinished or running)."""
    directory = Path(directory)
    spec = read_map(directory)
    points, infos = finished_points(directory, spec)
    if not points:
        raise CrestrlError(f"{directory}: none of the map's {spec.total} points is done yet")
    rows = [point_row(p, infos[p.name]) for p in points]
    decided = {c for info in infos.values() for c in info.get("verdicts", {})}
    study = "3.3" if decided & set(STUDY_CLAIMS["3.3"]) else "3.2"
    if not decided:
        raise CrestrlError(f"{directory}: its points decide no claim of 3.2 or 3.3")
    sens = map_sensitivity(spec, points, rows)
    confirmed: list[dict[str, Any]] = []
    if (directory / "confirm").is_dir():
        c_points, c_infos = finished_points(directory, spec, confirm=True)
        confirmed = [point_row(p, c_infos[p.name]) for p in c_points]
    return MapView(
        directory,
        spec,
        points,
        infos,
        rows,
        sens,
        study,
        directory.name,
        len(confirmed),
        tuple(confirmed),
    )


# ----------------------------------------------------------------------------- closeness


def _p_shortfall(p: Any) -> float:
    """Decades of p above the level over the two decades from p = 1 to the level (0.01):
    0 at or below the level, 1 at p = 1 or with no test possible (no variation)."""
    if p is None or not math.isfinite(float(p)):
        return 1.0
    alpha = cl.EFFECT_ALPHA
    return min(1.0, max(0.0, math.log10(float(p) / alpha) / math.log10(1.0 / alpha)))


def _over(value: Any, limit: float) -> float:
    """How far ``value`` lies above ``limit``, as a fraction of it (0 when at or below)."""
    if value is None or not math.isfinite(float(value)):
        return math.inf
    return max(0.0, (float(value) - limit) / limit)


def _under(value: Any, limit: float) -> float:
    """How far ``value`` lies below ``limit``, as a fraction of it (0 when at or above)."""
    if value is None or not math.isfinite(float(value)):
        return 1.0
    return max(0.0, (limit - float(value)) / limit)


def shortfall(verdict: cl.Verdict) -> float | None:
    """How far ``verdict`` is from holding, normalised: 0 when it holds, None when it is
    undecided; else the largest shortfall of its criteria, each the distance of its number
    from the claim's threshold as a fraction of the threshold (a fraction of episodes below
    0.95, clusters above 4, a ratio below 1.02, ...) or, for a paired test, the decades of p
    above 0.01 over the two decades from p = 1 to 0.01 (1: no effect at all)."""
    if verdict.holds is None:
        return None
    if verdict.holds:
        return 0.0
    n = verdict.numbers
    parts: list[float]
    if verdict.claim == "3.3-lead":
        p_closed = n.get("distance_closed_wilcoxon_p")
        parts = [_p_shortfall(p_closed), _p_shortfall(n.get("arrived_fraction_wilcoxon_p"))]
    elif verdict.claim == "3.3-group":
        parts = [
            _over(n.get("nc_clusters_at_100"), cl.GROUP_MAX_AT_100),
            _over(n.get("nc_clusters_at_500"), cl.GROUP_MAX_AT_500),
        ]
    elif verdict.claim == "3.3-leaders-arrive":
        parts = [_under(n.get("fraction"), cl.LEADERS_ARRIVE_AT_LEAST)]
    elif verdict.claim == "3.3-all-arrive":
        parts = [
            _under(n.get("fraction"), cl.ALL_ARRIVE_AT_LEAST),
            _over(n.get("spread"), cl.ALL_ARRIVE_SPREAD),
        ]
    elif verdict.claim == "3.2-slower":
        parts = [_p_shortfall(n.get("wilcoxon_p")), _under(n.get("median_ratio"), cl.SLOWER_RATIO)]
    elif verdict.claim == "3.2-cluster":
        parts = [_p_shortfall(n.get("wilcoxon_p")), _under(n.get("relative_drop"), cl.CLUSTER_DROP)]
    elif verdict.claim == "3.2-arrive":
        missing = int(n.get("episodes_not_reaching_90pct") or 0)
        parts = [1.0 if missing else _over(n.get("max_steps_to_90pct"), cl.ARRIVE_32_WITHIN)]
    else:
        raise ValueError(f"no shortfall for claim {verdict.claim!r}")
    return float(max(parts))


def redecide(view: MapView, point: Point) -> dict[str, cl.Verdict]:
    """The claims of a finished point decided again, by the report's claim functions, from
    its kept per-episode rows (``episodes.csv``): the verdicts with their numbers, which
    ``point.json`` keeps only as text."""
    from crestrl.reproduce.report import read_rows
    from crestrl.reproduce.run import verdicts_32, verdicts_33

    rows = read_rows(view.directory / "points" / point.name / "episodes.csv")
    cap = int(tomllib.loads(point.config_toml)["episode"]["max_steps"])
    by_case: dict[str, list[dict[str, Any]]] = {}
    for r in rows:
        by_case.setdefault(str(r["case"]), []).append(r)
    if view.study == "3.3":
        found = verdicts_33(by_case.get("with_leaders", []), by_case.get("no_leaders", []), cap)
    else:
        found = verdicts_32(by_case.get("cil", []), by_case.get("coa", []), cap)
    return {v.claim: v for v in found}


def _with_leaders(view: MapView, point: Point) -> list[dict[str, Any]]:
    from crestrl.reproduce.report import read_rows

    rows = read_rows(view.directory / "points" / point.name / "episodes.csv")
    return [r for r in rows if r["case"] == "with_leaders"]


def grouping_shares(view: MapView) -> dict[tuple[float, float], tuple[int, int]]:
    """For each pair of thresholds of :data:`GROUP_AT_100` x :data:`GROUP_AT_500`: at how
    many of the map's feasible points early grouping holds, and of how many it decides,
    decided again by :func:`crestrl.reproduce.claims.group_early` from each point's rows."""
    from crestrl.reproduce.cases import CONTACT_FACTOR

    rows = [_with_leaders(view, p) for p in view.points if not view.infos[p.name].get("infeasible")]
    out = {}
    for a in GROUP_AT_100:
        for b in GROUP_AT_500:
            found = [cl.group_early(r, CONTACT_FACTOR, max_at_100=a, max_at_500=b) for r in rows]
            decided = [v for v in found if v.holds is not None]
            out[(a, b)] = (sum(v.holds is True for v in decided), len(decided))
    return out


def _grouping(view: MapView) -> list[str]:
    shares = grouping_shares(view)
    lines = [
        f"### Early grouping under other thresholds (`{view.name}`)",
        "",
        "The claim asks for at most 4 clusters of all NC cells at step 100 and at most 3 at "
        "step 500, mean over a point's episodes: Fig. 6B's two groups, one per kind, with a "
        "straggler each ([docs/model/open-choices.md 2.19](../model/open-choices.md#model-2.19)"
        "). The share of the mapped points where it holds under other thresholds, decided "
        "again from each point's rows; bold: the claim's own, 2 and 2 the strict reading "
        "without stragglers.",
        "",
        "| at most, step 100 | " + " | ".join(f"step 500: {b:g}" for b in GROUP_AT_500) + " |",
        "|---|" + "---|" * len(GROUP_AT_500),
    ]
    for a in GROUP_AT_100:
        cells = []
        for b in GROUP_AT_500:
            k, n = shares[(a, b)]
            cell = f"{100 * k / n:.0f} % ({k} of {n})" if n else "-"
            if (a, b) == (cl.GROUP_MAX_AT_100, cl.GROUP_MAX_AT_500):
                cell = f"**{cell}**"
            cells.append(cell)
        lines.append(f"| {a:g} | " + " | ".join(cells) + " |")
    return lines


def closest_points(view: MapView) -> list[dict[str, Any]]:
    """The map's finished points, closest to holding every claim of its study first: fewest
    claims not holding (failing or undecided), then the smallest sum of the failing claims'
    :func:`shortfall`, then the design's order. Each entry: ``point``, ``not_holding``,
    ``shortfall`` and ``verdicts`` (claim -> :class:`~crestrl.reproduce.claims.Verdict`)."""
    out = []
    for p in view.points:
        if view.infos[p.name].get("infeasible"):  # no cells placed there, nothing to decide
            continue
        verdicts = redecide(view, p)
        claims = [c for c in STUDY_CLAIMS[view.study] if c in verdicts]
        gaps = [shortfall(verdicts[c]) for c in claims]
        not_holding = sum(verdicts[c].holds is not True for c in claims)
        total = sum(g for g in gaps if g is not None)
        out.append(
            {"point": p, "not_holding": not_holding, "shortfall": total, "verdicts": verdicts}
        )
    return sorted(out, key=lambda e: (e["not_holding"], e["shortfall"], e["point"].index))


# ----------------------------------------------------------------------------- the text


def _interval(k: int, n: int) -> tuple[float, float]:
    """Clopper-Pearson 95 % interval of a share k / n."""
    from scipy.stats import beta

    lo = 0.0 if k == 0 else float(beta.ppf(0.025, k, n - k + 1))
    hi = 1.0 if k == n else float(beta.ppf(0.975, k + 1, n - k))
    return lo, hi


def _share(view: MapView, claim: str) -> str:
    held = sum(r.get(claim) == "holds" for r in view.rows)
    failed = sum(r.get(claim) == "fails" for r in view.rows)
    undecided = sum(r.get(claim) == "undecided" for r in view.rows)
    n = held + failed
    if n == 0:
        return f"no point decides it ({undecided} undecided)"
    lo, hi = _interval(held, n)
    text = (
        f"**{100 * held / n:.0f} %**: {held} of {n} points (95 % interval {100 * lo:.0f}-"
        f"{100 * hi:.0f} %); "
        f"{len(view.rows)} of {view.spec.total} points done"
    )
    infeasible = sum(bool(r.get("infeasible")) for r in view.rows)
    text += f", {undecided} undecided" if undecided else ""
    return text + (f", {infeasible} could not place their cells" if infeasible else "")


def _influential(view: MapView, claim: str) -> str:
    """The claim's most influential choices: the first of its measures with indices, its
    ``TOP`` axes by S1 with the 95 % interval S1 +- S1_conf; or why none yet."""
    notes = []
    for measure in CLAIM_MEASURES[claim]:
        mine = [r for r in view.sens if r["measure"] == measure]
        if not mine:
            continue
        if mine[0]["note"] or all(r["S1"] is None for r in mine):
            notes.append(mine[0]["note"])
            continue
        best = sorted((r for r in mine if r["S1"] is not None), key=lambda r: -r["S1"])[:TOP]
        cells = []
        for r in best:
            s1 = r["S1"]
            half = r["S1_conf"]
            if half is None or not math.isfinite(half):  # the bootstrap found no spread
                cells.append(f"`{r['param']}` {s1:.2f} (no interval: too little spread)")
            else:
                cells.append(f"`{r['param']}` {s1:.2f} ({s1 - half:.2f} to {s1 + half:.2f})")
        return f"{measure}, S1 (95 % interval): " + "; ".join(cells)
    design = "sobol" if view.spec.design == "saltelli" else "rbd_fast"
    if any(f"of {view.spec.total} points done" in n for n in notes):
        text = (
            f"none yet: {len(view.rows)} of {view.spec.total} points done, fewer than "
            f"{MIN_SENSITIVITY_POINTS[design]} (below)"
        )
    else:
        text = "none: " + (notes[0] if notes else "no measure of the claim has a value")
    order, how, score = ranked_axes(claim, view.spec, view.points, view.rows, view.sens)
    hints = [i for i in order[:TOP] if math.isfinite(score[i])]
    if "Spearman" in how and hints:
        text += "; largest absolute Spearman correlation with its measures (a hint, not an index): "
        text += ", ".join(f"`{view.spec.axes[i].key}` {score[i]:.2f}" for i in hints)
    return text


def _figure_name(view: MapView, claim: str) -> str:
    return f"{view.name}-{claim}.png"


def _values(point: Point) -> str:
    return ", ".join(f"`{s}`" for s in point.sets)


def _decision(views: Sequence[MapView]) -> list[str]:
    lines = ["## The decision", ""]
    lines += [
        "3.1's claims compare the learned agents with the agent-based model, which is their "
        "reference; none is a claim of the agent-based model alone, so no map decides them "
        "(the report decides them, at the paper's values). The agent-based claims are those of "
        "3.2 (a map of `leaders_coa`) and of 3.3 (a map of `leaders_followers`). A point holds "
        "its study's claims when every one of them holds there; **closest** means: fewest "
        "claims not holding (failing or undecided), then the smallest sum of the failing "
        "claims' shortfalls, each the distance of the claim's number from its threshold as a "
        "fraction of the threshold (the fraction of episodes in which every leader arrived "
        "below 0.95, clusters above 4 at step 100 or 3 at step 500, ...), or for a paired "
        "test the decades of p above 0.01 over the two decades from p = 1 to 0.01 (1: no "
        "effect at all); the largest of a claim's criteria counts. The numbers are the "
        "report's claim functions on the point's kept rows.",
        "",
    ]
    studies = {v.study: v for v in views}
    holding: dict[str, bool] = {}
    if "3.2" not in studies:
        lines += [
            "- **3.2: no map yet.** No kept map of `leaders_coa` exists, so nothing here says "
            "where the 3.2 claims hold; a point where every agent-based claim of 3.1-3.3 holds "
            "cannot be named until one does.",
        ]
    for study in ("3.2", "3.3"):
        view = studies.get(study)
        if view is None:
            continue
        ranked = closest_points(view)
        every = [e for e in ranked if e["not_holding"] == 0]
        n_claims = len(STUDY_CLAIMS[study])
        head = (
            f"- **{study}** ({view.name}, {len(view.rows)} of {view.spec.total} points done, "
            f"{view.rule}): "
        )
        holding[study] = bool(every)
        if every:
            shown = ", ".join(f"p{e['point'].index:04d}" for e in every[:10])
            lines.append(
                head + f"**every {study} claim holds at {len(every)} of {len(view.rows)} "
                f"points** ({shown}{', ...' if len(every) > 10 else ''})."
            )
            lines += _confirmation(view, [e["point"].index for e in every], holders=True)
            continue
        best = ranked[0]
        p = best["point"]
        lines.append(
            head + f"**no point holds every {study} claim.** The closest is point "
            f"{p.index} (`{p.name}`), where {n_claims - best['not_holding']} of its {n_claims} "
            f"claims hold (summed shortfall {best['shortfall']:.2f}): {_values(p)}."
        )
        lines += ["", "  | claim | there | shortfall |", "  |---|---|---|"]
        for c in STUDY_CLAIMS[study]:
            v = best["verdicts"].get(c)
            if v is None:
                continue
            mark = {True: "holds", False: "fails", None: "undecided"}[v.holds]
            gap = shortfall(v)
            lines.append(
                f"  | {c} | {mark}: {v.summary} | {'-' if gap is None else f'{gap:.2f}'} |"
            )
        lines.append("")
        counts: dict[int, int] = {}
        for e in ranked:
            counts[n_claims - e["not_holding"]] = counts.get(n_claims - e["not_holding"], 0) + 1
        spread = ", ".join(
            f"{k} of {n_claims} at {counts[k]}" for k in sorted(counts, reverse=True)
        )
        lines.append(f"  Claims holding per point: {spread} points.")
        lines += _confirmation(view, [e["point"].index for e in ranked[:1]], holders=False)
    done_all = all(len(v.rows) == v.spec.total for v in views)
    if not done_all:
        last = "No scenario is shipped from a map that is unfinished: the decision may change as "
        last += "its points are done."
    elif holding and all(holding.values()):
        last = (
            "Before a scenario is shipped from such a point, it must be confirmed on the "
            "paper's fields (`crestrl map --confirm`) and, for 3.1-3.3 together, a 3.2 map "
            "must say the same of its choices."
        )
    else:
        failing = [k for k, v in sorted(holding.items()) if not v]
        last = (
            f"**No scenario is shipped**: no point of the {' and '.join(failing)} map holds "
            f"every {' or '.join(failing)} claim, so no setting of the mapped choices makes "
            "every agent-based claim of 3.1-3.3 hold under the paper's follower rule; the "
            "closest point and its numbers are above."
        )
    return [*lines, "", last]


def _confirmation(view: MapView, cited: Sequence[int], *, holders: bool) -> list[str]:
    """How the points rerun on the paper's fields (``--confirm``) compare with their rows on
    the map's own fields: verdicts kept, and the cited points there (``holders``: the points
    holding every claim, else the closest one)."""
    if view.fields == "paper":
        return []
    if not view.confirmed_rows:
        return [
            "",
            "  Not yet confirmed on the paper's fields (`crestrl map --confirm`): the verdicts "
            f"above are those of the {view.fields} fields.",
        ]
    claims = STUDY_CLAIMS[view.study]
    mapped = {int(r["point"]): r for r in view.rows}
    same = total = 0
    flips: list[str] = []
    for r in view.confirmed_rows:
        m = mapped.get(int(r["point"]))
        if m is None:
            continue
        for c in claims:
            total += 1
            if m.get(c) == r.get(c):
                same += 1
            else:
                flips.append(f"p{int(r['point']):04d} {c} {m.get(c)} -> {r.get(c)}")
    line = (
        f"  Confirmed on the paper's fields: {len(view.confirmed_rows)} points rerun "
        f"(`crestrl map --confirm`); {same} of {total} of their verdicts are the same there"
    )
    line += f" ({'; '.join(flips[:6])}{'; ...' if len(flips) > 6 else ''})." if flips else "."
    out = ["", line]
    confirmed = {int(r["point"]): r for r in view.confirmed_rows}
    checked = [i for i in cited if i in confirmed]
    if holders and checked:
        still = sum(all(confirmed[i].get(c) == "holds" for c in claims) for i in checked)
        out.append(
            f"  Of the {len(checked)} of these points confirmed, every claim still holds at "
            f"{still} on the paper's fields."
        )
    elif checked:
        r = confirmed[checked[0]]
        there = ", ".join(f"{c} {r.get(c)}" for c in claims)
        out.append(f"  The closest point on the paper's fields: {there}.")
    return out


def _arrival(path: Path, views: Sequence[MapView]) -> list[str]:
    """The section on arrival within a distance, from ``benchmarks/chain_arrival.py``."""
    data = json.loads(path.read_text("utf-8"))
    limits = data["limits"]
    claims = [c for c in STUDY_CLAIMS["3.3"] if c in next(iter(limits.values()))["verdicts"]]
    lines = [
        "## Arrival that means arrival",
        "",
        'Under `arrival.rule = "chain"` a cell touching an arrived cell counts as arrived '
        "wherever that is; `arrival.chain_max_distance` counts it only within that distance of "
        "the nearest placode centre (0: any distance, the default; the placode centres lie "
        "0.25 below the top wall, direct contact at most 0.5 below them, a second row at about "
        "1). The report's agent-based 3.3 claims under the paper's follower rule at each "
        "limit, decided by the report's claim functions on its starts "
        f"({data['starts']}, seed {data['seed']}; cap {data['max_steps']:,} steps, control to "
        f"step {data['control_steps']:,}; the paper's fields; `benchmarks/chain_arrival.py`):",
        "",
        "| limit | "
        + " | ".join(claims)
        + " | arrivals: all, deeper than 1.05 / 2.05 below the centres, lowest y | episodes "
        "as at the default |",
        "|---|" + "---|" * len(claims) + "---|---|",
    ]
    for limit, entry in limits.items():
        cells = []
        for c in claims:
            v = entry["verdicts"][c]
            mark = {True: "holds", False: "**fails**", None: "undecided"}[v["holds"]]
            cells.append(f"{mark}: {v['summary']}")
        deep = entry.get("arrivals_deeper_than")
        if deep is None:
            arr, same = "not recorded in the kept rows", "-"
        else:
            low = entry["lowest_arrival_height"]
            arr = f"{entry['arrivals']}, {deep['1.05']} / {deep['2.05']}, " + (
                "-" if low is None else f"{low:.2f}"
            )
            same = str(entry.get("episodes_as_default", "-"))
        name = "0 (default: the report's kept rows)" if entry.get("from") else limit
        lines.append(f"| {name} | " + " | ".join(cells) + f" | {arr} | {same} |")
    if data.get("control_without_arrivals"):
        lines += [
            "",
            "No follower arrived in the leaders-removed control at the default, and the limit "
            "acts only once a cell has arrived, so the control is the same at every limit (the "
            "kept rows).",
        ]
    for v in views:
        axis = next((a for a in v.spec.axes if a.key == "arrival.chain_max_distance"), None)
        if axis is not None and not axis.categorical:
            lines += [
                "",
                f"The map `{v.name}` varies the limit over {axis.low:g}-{axis.high:g}, so none "
                "of its points counts a chain at any distance, as the report does.",
            ]
    return [*lines, ""]


def page_text(views: Sequence[MapView], folder: str, arrival: Path | None = None) -> str:
    """The page's Markdown for the maps ``views``, its figures in ``folder`` (relative to the
    page); ``arrival``: a ``chain_arrival.json`` to add."""
    lines = [
        PAGE_MARK,
        "",
        "# Where the paper's claims hold",
        "",
        "The [reproduction report](report.md) decides each claim at one setting of the "
        "choices the paper leaves open. This page says where in the space of those choices "
        "each agent-based claim of 3.2 and 3.3 holds, from the kept maps ([the map "
        "guide](../guide/map.md); [the open choices, "
        "docs/model/open-choices.md 2.19](../model/open-choices.md#model-2.19)). It is written by "
        "`crestrl map --page` from the maps' directories, so it cannot drift from them.",
        "",
    ]
    for v in views:
        done = len(v.rows)
        status = (
            f"**unfinished: {done} of {v.spec.total} points done**"
            if done < v.spec.total
            else f"all {v.spec.total} points done"
        )
        lines.append(
            f"- `map/{v.name}`: {v.spec.source}, {v.rule}; {len(v.spec.axes)} open choices "
            f"({', '.join(f'`{a.key}`' for a in v.spec.axes)}), {v.spec.design} design of "
            f"{v.spec.total} points, {v.spec.starts} paired starts each, C3a fields: "
            f"{v.fields} ({v.confirmed} points confirmed on the paper's fields); {status}."
        )
    lines += [
        "",
        "## Where each claim holds",
        "",
        "Share of the mapped space: the points of the space-filling design where the claim "
        "holds (each point stands for an equal share of the space), with a binomial 95 % "
        "interval as if they were a random sample of it.",
        "",
        "| claim | section | map | holds at (share of the mapped space) | most influential "
        "choices | phase diagram |",
        "|---|---|---|---|---|---|",
    ]
    studies = {v.study: v for v in views}
    for study in ("3.2", "3.3"):
        view = studies.get(study)
        for c in STUDY_CLAIMS[study]:
            section = cl.STATEMENTS[c][0]
            text = cl.STATEMENTS[c][1]
            if view is None:
                lines.append(
                    f"| {text} | {section} | none | not mapped yet (no map of `leaders_coa`) "
                    "| - | - |"
                )
                continue
            fig = f"[{c}]({folder}/{_figure_name(view, c)})"
            lines.append(
                f"| {text} | {section} | `{view.name}` | {_share(view, c)} | "
                f"{_influential(view, c)} | {fig} |"
            )
    for view in views:
        by_note: dict[str, list[str]] = {}
        for r in view.sens:
            if r["note"] and r["measure"] not in by_note.setdefault(r["note"], []):
                by_note[r["note"]].append(r["measure"])
        for note, measures in sorted(by_note.items()):
            names = ", ".join(f"`{m}`" for m in measures)
            lines += ["", f"Sensitivity of `{view.name}`, no indices for {names}: {note}."]
    for view in views:
        if view.study == "3.3":
            lines += ["", *_grouping(view)]
    lines += [""]
    lines += _decision(views)
    lines += ["", "## Phase diagrams", ""]
    for view in views:
        for c in STUDY_CLAIMS[view.study]:
            lines += [
                f"### {c} (`{view.name}`)",
                "",
                f"![{c} over the two most influential choices]({folder}/{_figure_name(view, c)})",
                "",
            ]
    if arrival is not None and arrival.is_file():
        lines += _arrival(arrival, views)
    return "\n".join(lines).rstrip("\n") + "\n"


def write_page(page: Path, maps: Sequence[Path], *, force: bool = False) -> list[Path]:
    """Write ``page`` (Markdown) and its phase diagrams into the folder beside it named as
    the page without ``.md``, from the maps in ``maps``; refuses (one line) a page file this
    module did not write (without ``force``) and two maps of one study. Returns the page
    and the figures."""
    page = Path(page)
    if page.suffix != ".md":
        raise CrestrlError(f"--page {page}: give a Markdown file name ending in .md")
    if page.is_file() and not force:
        first = page.read_text("utf-8", errors="replace").split("\n", 1)[0]
        if first != PAGE_MARK:
            raise CrestrlError(
                f"--page {page} exists and was not written by crestrl map --page; pass --force "
                "to replace it or choose another file"
            )
    views = [load_map(m) for m in maps]
    studies = [v.study for v in views]
    if len(set(studies)) < len(studies):
        raise CrestrlError("--from: give one map of each study (3.2, 3.3), not two of one")
    views.sort(key=lambda v: v.study)
    folder = page.with_suffix("")
    folder.mkdir(parents=True, exist_ok=True)
    written = [page]
    for view in views:
        for c in STUDY_CLAIMS[view.study]:
            order, how, _ = ranked_axes(c, view.spec, view.points, view.rows, view.sens)
            written.append(
                phase_diagram(
                    folder / _figure_name(view, c),
                    c,
                    view.spec,
                    view.rows,
                    order[:2],
                    done=len(view.rows),
                    how=how,
                )
            )
    arrival = folder / ARRIVAL_FILE
    text = page_text(views, os.path.relpath(folder, page.parent), arrival)
    atomic.write_text(page, text)
    return written
