"""The report of ``crestrl reproduce``: every claim beside our numbers, as Markdown and JSON."""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from crestrl.io import atomic
from crestrl.reproduce.attribution import attribute
from crestrl.reproduce.claims import STATEMENTS, Verdict, across_seeds

__all__ = [
    "Claim",
    "across",
    "append_source_check",
    "budget_study",
    "claim",
    "compare_verdicts",
    "gamma_study",
    "jsonable",
    "read_rows",
    "report_json",
    "trend",
    "verdicts",
    "write_report",
    "write_rows",
]


@dataclass
class Claim:
    """One paper claim measured for one policy, as the report shows it."""

    id: str
    section: str
    claim: str
    policy: str
    test: str
    numbers: dict[str, Any]
    holds: bool | None
    summary: str
    #: The training runs behind it: "seed{i}", "budget{m}x"; "" for the agent-based model and
    #: for a claim over every seed.
    train: str = ""
    verdict: Verdict | None = None

    def as_json(self) -> dict[str, Any]:
        """The claim as a JSON-ready dict (as in ``report.json``)."""
        return {
            "train": self.train,
            "id": self.id,
            "section": self.section,
            "claim": self.claim,
            "policy": self.policy,
            "test": self.test,
            "numbers": jsonable(self.numbers),
            "holds": self.holds,
            "summary": self.summary,
        }


def claim(
    verdict: Verdict, policy: str, extra: Mapping[str, Any] | None = None, train: str = ""
) -> Claim:
    """The report's entry for ``verdict``; ``extra`` numbers describe, they decide nothing."""
    section, text = STATEMENTS[verdict.claim]
    numbers = {**verdict.numbers, **(extra or {})}
    return Claim(
        verdict.claim,
        section,
        text,
        policy,
        verdict.test,
        numbers,
        verdict.holds,
        verdict.summary,
        train,
        verdict,
    )


def _seed_claims(claims: Sequence[Claim]) -> dict[tuple[str, str], list[Claim]]:
    groups: dict[tuple[str, str], list[Claim]] = {}
    for c in claims:
        if c.train.startswith("seed"):
            groups.setdefault((c.id, c.policy), []).append(c)
    return groups


def across(claims: Sequence[Claim]) -> list[Claim]:
    """The report's main entries: each claim of the agent-based model as it is, and each
    learned claim over its training seeds (:func:`crestrl.reproduce.claims.across_seeds`),
    in the order they first appear."""
    groups = _seed_claims(claims)
    out: list[Claim] = []
    done: set[tuple[str, str]] = set()
    for c in claims:
        key = (c.id, c.policy)
        if not c.train:
            out.append(c)
        elif c.train.startswith("seed") and key not in done:
            done.add(key)
            seeds = groups[key]
            verdicts = [s.verdict for s in seeds if s.verdict is not None]
            out.append(claim(across_seeds(verdicts), c.policy))
    return out


def trend(holds: Sequence[bool | None]) -> str:
    """Whether training longer moves a verdict: "same" when every budget gives the same
    verdict, else the verdicts in order, e.g. "no -> yes -> yes"."""
    marks = ["n/a" if h is None else ("yes" if h else "no") for h in holds]
    return "same" if len(set(marks)) <= 1 else " -> ".join(marks)


def budget_study(
    claims: Sequence[Claim], scales: Sequence[int], controls: Sequence[str] = ()
) -> list[dict[str, Any]]:
    """One row per learned 3.2 / 3.3 claim: its verdict and summary at each budget multiple
    (1x: the first training seed's runs, ``m``x: the ``budget{m}x`` runs), :func:`trend` over
    the multiples, then the verdict and summary of each control run set (``controls``, e.g.
    ``paperfields``: 1x on the paper's fields)."""
    by: dict[tuple[str, str, str], Claim] = {
        (c.id, c.policy, c.train): c
        for c in claims
        if c.train and c.section.startswith(("3.2", "3.3"))
    }
    rows: list[dict[str, Any]] = []
    for cid, policy, train in by:
        if train != "seed0":
            continue
        row: dict[str, Any] = {"claim": cid, "policy": policy}
        holds = []
        for m in scales:
            c = by.get((cid, policy, "seed0" if m == 1 else f"budget{m}x"))
            h = None if c is None else c.holds
            holds.append(h)
            row[f"holds_{m}x"] = h
            row[f"summary_{m}x"] = "" if c is None else c.summary
        row["moves"] = trend(holds)
        for label in controls:
            c = by.get((cid, policy, label))
            row[f"control_{label}"] = None if c is None else c.holds
            row[f"control_summary_{label}"] = "" if c is None else c.summary
        rows.append(row)
    return rows


#: The 3.2 claim whose numbers count the CoA groups that never reached 90 % arrived.
_STUCK_CLAIM = "3.2-slower"


def _stuck(c: Claim | None) -> tuple[int | None, float | None]:
    """CoA groups never at 90 % arrived, and the median steps to 90 % (never: cap + 1)."""
    if c is None or "never_reached_90pct_coa" not in c.numbers:
        return None, None
    return int(c.numbers["never_reached_90pct_coa"]), float(c.numbers["median_steps_to_90pct_coa"])


def gamma_study(claims: Sequence[Claim], pairs: Mapping[str, str]) -> dict[str, Any]:
    """The gamma comparison: each training seed's 3.2 runs (``train`` = a key of ``pairs``,
    gamma as configured) beside the same seed's runs at gamma 1 with the time left as input
    (``train`` = ``pairs[key]``), on the same starts.

    Per seed: the CoA groups never at 90 % arrived and the median steps to 90 %; per learned
    3.2 claim: for how many seeds it holds in each setting. ``favours``: the setting with
    fewer stuck groups summed over the seeds (``"neither"`` on a tie, None without a seed
    measured in both); ``p``: the two-sided exact Wilcoxon signed-rank p of the per-seed
    counts (None below two seeds or when every pair is equal), which with five seeds cannot
    fall below 1/16 and so describes, it does not decide."""
    from crestrl.reproduce.stats import paired_wilcoxon

    by = {(c.id, c.policy, c.train): c for c in claims if c.section.startswith("3.2") and c.train}
    policies = list(dict.fromkeys(p for (cid, p, t) in by if cid == _STUCK_CLAIM))
    seeds: list[dict[str, Any]] = []
    for train, control in pairs.items():
        row: dict[str, Any] = {"train": train, "control": control}
        for key, label in (("default", train), ("gamma1", control)):
            found = [by.get((_STUCK_CLAIM, p, label)) for p in policies]
            n, med = _stuck(next((c for c in found if c is not None), None))
            row[f"never_90_{key}"], row[f"median_steps_to_90_{key}"] = n, med
        seeds.append(row)
    both = [
        r for r in seeds if r["never_90_default"] is not None and r["never_90_gamma1"] is not None
    ]
    totals = (sum(r["never_90_default"] for r in both), sum(r["never_90_gamma1"] for r in both))
    favours = None
    if both:
        favours = (
            "neither"
            if totals[0] == totals[1]
            else ("default" if totals[0] < totals[1] else "gamma1")
        )
    p = (
        paired_wilcoxon(
            [r["never_90_gamma1"] for r in both], [r["never_90_default"] for r in both], "two-sided"
        )
        if both
        else None
    )
    rows = []
    for cid, policy in dict.fromkeys((cid, p) for (cid, p, _) in by):
        row = {"claim": cid, "policy": policy}
        for key, which in (("default", 0), ("gamma1", 1)):
            got = [by.get((cid, policy, pair[which])) for pair in pairs.items()]
            row[f"holds_{key}"] = sum(1 for c in got if c is not None and c.holds)
            row[f"decided_{key}"] = sum(1 for c in got if c is not None and c.holds is not None)
        if row["decided_default"] or row["decided_gamma1"]:
            rows.append(row)
    return {
        "seeds": seeds,
        "claims": rows,
        "never_90_default": totals[0] if both else None,
        "never_90_gamma1": totals[1] if both else None,
        "seeds_compared": len(both),
        "favours": favours,
        "p": p,
    }


def jsonable(x: Any) -> Any:
    """``x`` with NumPy scalars as Python numbers and NaN / inf as None."""
    if isinstance(x, Mapping):
        return {str(k): jsonable(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [jsonable(v) for v in x]
    if isinstance(x, np.bool_):
        return bool(x)
    if isinstance(x, np.integer):
        return int(x)
    if isinstance(x, np.floating | float):
        return float(x) if math.isfinite(float(x)) else None
    return x


def _csv(v: Any) -> Any:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return ""
    return v


def write_rows(path: Path, rows: list[dict[str, Any]]) -> None:
    """Rows as CSV, the union of their keys as columns, a missing value empty."""
    keys: list[str] = []
    for r in rows:
        for k in r:
            if k not in keys:
                keys.append(k)
    atomic.write_csv(path, keys, [[_csv(r.get(k)) for k in keys] for r in rows])


def _cell(text: str) -> Any:
    if text == "":
        return None
    if text in ("True", "False"):
        return text == "True"
    for kind in (int, float):
        try:
            return kind(text)
        except ValueError:
            pass
    return text


def read_rows(path: Path) -> list[dict[str, Any]]:
    """Rows written by :func:`write_rows`, read back: an empty cell None, ``True`` / ``False``
    booleans, numbers as numbers, anything else text."""
    import csv

    with Path(path).open(newline="", encoding="utf-8") as fh:
        return [{k: _cell(v) for k, v in r.items()} for r in csv.DictReader(fh)]


def report_json(
    claims: Sequence[Claim],
    meta: Mapping[str, Any],
    budget_rows: Sequence[Mapping[str, Any]] = (),
    figures: Sequence[str] = (),
) -> dict[str, Any]:
    """The content of ``report.json``: ``meta``, the main entries (:func:`across`), every
    learned claim per training run (``claims_by_seed``), the budget study, the figures'
    paths relative to the report and what each failing learned claim comes down to
    (``attribution``, :func:`attribute`)."""
    report = jsonable(
        {
            **meta,
            "claims": [c.as_json() for c in across(claims)],
            "claims_by_seed": [c.as_json() for c in claims if c.train],
            "budget_study": list(budget_rows),
            "figures": list(figures),
        }
    )
    report["attribution"] = attribute(report)
    return report


def verdicts(report: Mapping[str, Any]) -> dict[str, dict[str, Any]]:
    """Every verdict of a ``report.json`` by a stable key, each ``{"holds", "summary"}``:
    ``CLAIM | POLICY`` over all seeds, ``seed{i} | CLAIM | POLICY`` per training seed (and
    ``gamma1-seed{i} | ...`` for the gamma comparison) and
    ``budget {m}x | CLAIM | POLICY`` for the budget study."""
    found: dict[str, dict[str, Any]] = {}
    found_in = [
        *report.get("claims", []),
        *report.get("claims_by_seed", []),
        *report.get("gamma_claims", []),
    ]
    for c in found_in:
        key = " | ".join(k for k in (c.get("train", ""), c["id"], c["policy"]) if k)
        found[key] = {"holds": c["holds"], "summary": c["summary"]}
    for r in report.get("budget_study", []):
        for k in r:
            if k.startswith("holds_"):
                m = k.removeprefix("holds_")
                found[f"budget {m} | {r['claim']} | {r['policy']}"] = {
                    "holds": r[k],
                    "summary": r[f"summary_{m}"],
                }
    return found


def compare_verdicts(
    ours: Mapping[str, Mapping[str, Any]], reference: Mapping[str, Mapping[str, Any]]
) -> dict[str, Any]:
    """The verdicts (:func:`verdicts`) both reports decide, compared: how many have the same
    ``holds`` and how many the same numbers (the same summary, to the reported digits), every
    one whose ``holds`` differs, and how many each report has that the other lacks."""
    shared = [k for k in reference if k in ours]
    differ = [
        {
            "verdict": k,
            "holds": ours[k]["holds"],
            "reference_holds": reference[k]["holds"],
            "summary": ours[k]["summary"],
            "reference_summary": reference[k]["summary"],
        }
        for k in shared
        if ours[k]["holds"] != reference[k]["holds"]
    ]
    return {
        "compared": len(shared),
        "same_verdict": len(shared) - len(differ),
        "same_numbers": sum(ours[k]["summary"] == reference[k]["summary"] for k in shared),
        "differ": differ,
        "not_evaluated_here": sum(k not in ours for k in reference),
        "not_in_reference": sum(k not in reference for k in ours),
    }


def append_source_check(out: Path, source: Mapping[str, Any]) -> dict[str, Any]:
    """Compare the report in ``out`` with ``source`` (a pretrained set's record of the report it
    was exported from: ``budget``, ``seed``, ``verdicts``), add the comparison to
    ``report.json`` (``source_check``, with ``source``: that report's budget, seed and number
    of verdicts) and write ``report.md`` again, which then ends with its section."""
    from crestrl.reproduce.report_page import report_md

    report = json.loads((out / "report.json").read_text())
    check = compare_verdicts(verdicts(report), source["verdicts"])
    check["source"] = {
        "budget": source["budget"],
        "seed": source["seed"],
        "verdicts": len(source["verdicts"]),
    }
    report["source_check"] = check
    atomic.write_json(out / "report.json", jsonable(report))
    atomic.write_text(out / "report.md", report_md(jsonable(report)))
    return check


def write_report(out: Path) -> Path:
    """Write ``out/report.md`` again from ``out/report.json`` (``crestrl reproduce report``)."""
    from crestrl.errors import CrestrlError
    from crestrl.reproduce.report_page import report_md

    path = out / "report.json"
    try:
        text = report_md(json.loads(path.read_text(encoding="utf-8")))
    except (ValueError, KeyError, TypeError, AttributeError, IndexError) as e:
        raise CrestrlError(
            f"{path} is not the report.json of a crestrl reproduce run ({type(e).__name__}: "
            f"{e}); nothing was written"
        ) from None
    atomic.write_text(out / "report.md", text)
    return out / "report.md"
