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
from crestrl.reproduce.claims import STATEMENTS, Verdict, across_seeds

__all__ = [
    "CLAIMS_PAGE",
    "Claim",
    "across",
    "append_source_check",
    "budget_study",
    "claim",
    "compare_verdicts",
    "jsonable",
    "read_rows",
    "report_md",
    "section_cell",
    "trend",
    "verdicts",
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


def budget_study(claims: Sequence[Claim], scales: Sequence[int]) -> list[dict[str, Any]]:
    """One row per learned 3.2 / 3.3 claim: its verdict and summary at each budget multiple
    (1x: the first training seed's runs, ``m``x: the ``budget{m}x`` runs) and :func:`trend`."""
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
        rows.append(row)
    return rows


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


def _mark(holds: bool | None) -> str:
    return "n/a" if holds is None else ("yes" if holds else "**no**")


def _count(v: Any) -> str:
    return "-" if v is None else f"{v:,}"


#: The page on where the claims hold over the open choices (``crestrl map --page``), beside
#: the kept report in docs/results; the report's 3.3 rows link to it.
CLAIMS_PAGE = "where_claims_hold.md"


def section_cell(c: Claim) -> str:
    """The section cell of a claim's row in the report: its section, and for 3.3 a link to
    :data:`CLAIMS_PAGE`, which says where in the space of the open choices the claim holds."""
    if c.section.startswith("3.3"):
        return f"{c.section}, [where it holds]({CLAIMS_PAGE})"
    return c.section


def report_md(
    claims: list[Claim],
    figures: list[Path],
    out: Path,
    meta: dict[str, Any],
    budget_rows: Sequence[Mapping[str, Any]] = (),
) -> str:
    """The Markdown report: every claim (learned ones over all training seeds), each learned
    claim per seed, the budget study, training budgets beside the paper's, and the figures."""
    seeds = meta["train_seeds"]
    source = (
        f"the pretrained set `{meta['pretrained']['set']}` (trained at budget "
        f"`{meta['pretrained']['budget']}`), evaluated without training"
        if meta.get("pretrained")
        else "runs trained here"
    )
    lines = [
        "# crestrl reproduce: the paper's claims beside our numbers",
        "",
        f"Evaluation budget `{meta['budget']}`, seed {meta['seed']} (the starts), targets "
        f"{', '.join(meta['targets'])}; {meta['wall_minutes']:.1f} min on this machine. "
        f"Learned agents: {source}; {len(seeds)} training seed(s) ({', '.join(map(str, seeds))}).",
        "",
        "Every case compared starts from the same initial configurations (episode k of the "
        "seed). 'learned' is the DDPG policy; 'rule' is the agent-based model (gradient "
        "following) on the same cases. A learned claim holds only when it holds for every "
        "training seed (it fails when one seed fails; n/a when no seed fails but some have too "
        "little data); each seed's verdict is listed below. A claim that does not hold is "
        "reported as not holding; n/a: too little data to decide.",
        "",
        "| claim | section | policy | test | ours | holds |",
        "|---|---|---|---|---|---|",
    ]
    for c in across(claims):
        lines.append(
            f"| {c.claim} | {section_cell(c)} | {c.policy} | {c.test} | {c.summary} | "
            f"{_mark(c.holds)} |"
        )
    per_seed = [c for c in claims if c.train.startswith("seed")]
    if per_seed:
        lines += [
            "",
            "## Each learned claim per training seed",
            "",
            "| claim | policy | training seed | ours | holds |",
            "|---|---|---|---|---|",
        ]
        order = sorted(per_seed, key=lambda c: (per_seed.index(_first(per_seed, c)), c.train))
        for c in order:
            i = int(c.train.removeprefix("seed"))
            lines.append(
                f"| {c.id} | {c.policy} | {c.train} (seed {seeds[i]}) | {c.summary} | "
                f"{_mark(c.holds)} |"
            )
    if budget_rows:
        scales = [k.removeprefix("holds_") for k in budget_rows[0] if k.startswith("holds_")]
        lines += [
            "",
            "## Budget study: does training longer move the collective claims?",
            "",
            "Each collective stage trained again with the first training seed at "
            + ", ".join(scales)
            + " its training budget (1x: the runs above); the same starts.",
            "",
            "| claim | policy | " + " | ".join(scales) + " | training more |",
            "|---|---|" + "---|" * len(scales) + "---|",
        ]
        for r in budget_rows:
            cells = [f"{_mark(r[f'holds_{m}'])}: {r[f'summary_{m}']}" for m in scales]
            lines.append(
                f"| {r['claim']} | {r['policy']} | " + " | ".join(cells) + f" | {r['moves']} |"
            )
    if meta.get("training"):
        lines += [
            "",
            "## Training budgets: ours beside the paper's",
            "",
            "World steps and training episodes each run trained (summed over its parallel "
            "worlds), and the paper's budget of the same stage.",
            "",
            "| run | world steps | episodes | paper | where |",
            "|---|---|---|---|---|",
        ]
        for t in meta["training"]:
            lines.append(
                f"| {t['run']} | {_count(t['world_steps'])} | {_count(t['episodes'])} | "
                f"{t['paper']} | `{t['path']}` |"
            )
    lines += ["", "## Figures", ""]
    for f in figures:
        rel = f.relative_to(out)
        if f.suffix == ".png":
            lines += [f"![{rel}]({rel})", ""]
        else:
            lines += [f"- [{rel}]({rel})"]
    lines += [
        "",
        "The numbers behind each figure are in the CSV and JSON files beside it; "
        "`report.json` holds every claim with its numbers and `holds` (`claims_by_seed`: per "
        "training seed; `budget_study`; `training`).",
        "",
    ]
    return "\n".join(lines)


def _first(claims: Sequence[Claim], c: Claim) -> Claim:
    return next(x for x in claims if (x.id, x.policy) == (c.id, c.policy))


def verdicts(report: Mapping[str, Any]) -> dict[str, dict[str, Any]]:
    """Every verdict of a ``report.json`` by a stable key, each ``{"holds", "summary"}``:
    ``CLAIM | POLICY`` over all seeds, ``seed{i} | CLAIM | POLICY`` per training seed and
    ``budget {m}x | CLAIM | POLICY`` for the budget study."""
    found: dict[str, dict[str, Any]] = {}
    for c in [*report.get("claims", []), *report.get("claims_by_seed", [])]:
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


_SOURCE_HEADING = "\n## Against the report this pretrained set was exported from\n"


def _source_check_md(
    check: Mapping[str, Any], source: Mapping[str, Any], report: Mapping[str, Any]
) -> str:
    lines = [
        "",
        _SOURCE_HEADING.strip(),
        "",
        f"That report (evaluation budget `{source['budget']}`, seed {source['seed']}) decided "
        f"{len(source['verdicts'])} verdicts (claims over all seeds, per seed and in the budget "
        f"study). Of the {check['compared']} that both reports decide, "
        f"**{check['same_verdict']} have the same verdict** and {check['same_numbers']} the "
        "same numbers to the reported digits; "
        f"{check['not_evaluated_here']} of that report's verdicts were not evaluated here.",
    ]
    if (source["budget"], source["seed"]) != (report["budget"], report["seed"]):
        lines += [
            "",
            f"This run used evaluation budget `{report['budget']}` and seed {report['seed']}, so "
            "its starts differ and the numbers are not expected to match.",
        ]
    if check["differ"]:
        lines += ["", "| verdict | here | there |", "|---|---|---|"]
        for d in check["differ"]:
            lines.append(
                f"| {d['verdict']} | {_mark(d['holds'])}: {d['summary']} | "
                f"{_mark(d['reference_holds'])}: {d['reference_summary']} |"
            )
    return "\n".join(lines) + "\n"


def append_source_check(out: Path, source: Mapping[str, Any]) -> dict[str, Any]:
    """Compare the report in ``out`` with ``source`` (a pretrained set's record of the report it
    was exported from: ``budget``, ``seed``, ``verdicts``), add the comparison to
    ``report.json`` (``source_check``) and its section to the end of ``report.md`` (replacing
    the section of an earlier comparison)."""
    report = json.loads((out / "report.json").read_text())
    check = compare_verdicts(verdicts(report), source["verdicts"])
    report["source_check"] = check
    md = (out / "report.md").read_text().split(_SOURCE_HEADING)[0].rstrip("\n") + "\n"
    atomic.write_json(out / "report.json", jsonable(report))
    atomic.write_text(out / "report.md", md + _source_check_md(check, source, report))
    return check
