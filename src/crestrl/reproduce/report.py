"""The report of ``crestrl reproduce``: every claim beside our numbers, as Markdown and JSON."""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from crestrl.io import atomic
from crestrl.reproduce.claims import STATEMENTS, Verdict

__all__ = ["Claim", "claim", "jsonable", "report_md", "write_rows"]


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

    def as_json(self) -> dict[str, Any]:
        """The claim as a JSON-ready dict (as in ``report.json``)."""
        return {
            "id": self.id,
            "section": self.section,
            "claim": self.claim,
            "policy": self.policy,
            "test": self.test,
            "numbers": jsonable(self.numbers),
            "holds": self.holds,
            "summary": self.summary,
        }


def claim(verdict: Verdict, policy: str, extra: Mapping[str, Any] | None = None) -> Claim:
    """The report's entry for ``verdict``; ``extra`` numbers describe, they decide nothing."""
    section, text = STATEMENTS[verdict.claim]
    numbers = {**verdict.numbers, **(extra or {})}
    return Claim(
        verdict.claim, section, text, policy, verdict.test, numbers, verdict.holds, verdict.summary
    )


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


def report_md(claims: list[Claim], figures: list[Path], out: Path, meta: dict[str, Any]) -> str:
    """The text of ``report.md``: every claim with our number and whether it holds, then the
    figures.
    """
    lines = [
        "# crestrl reproduce: the paper's claims beside our numbers",
        "",
        f"Budget `{meta['budget']}`, seed {meta['seed']}, targets {', '.join(meta['targets'])}; "
        f"{meta['wall_minutes']:.1f} min on this machine. Training runs: "
        + ", ".join(f"`{k}` = `{v}`" for k, v in meta["runs"].items())
        + ".",
        "",
        "Every case compared starts from the same initial configurations (episode k of the "
        "seed). 'learned' is the DDPG policy; 'rule' is the agent-based model (gradient "
        "following) on the same cases. A claim that does not hold is reported as not holding; "
        "n/a: too little data to decide.",
        "",
        "| claim | section | policy | test | ours | holds |",
        "|---|---|---|---|---|---|",
    ]
    for c in claims:
        mark = "n/a" if c.holds is None else ("yes" if c.holds else "**no**")
        lines.append(f"| {c.claim} | {c.section} | {c.policy} | {c.test} | {c.summary} | {mark} |")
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
        "`report.json` holds every claim with its numbers and `holds`.",
        "",
    ]
    return "\n".join(lines)
