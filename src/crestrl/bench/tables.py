"""The Markdown pieces of ``bench.md``: numbers, row tables and ratio tables."""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

__all__ = ["capitalised", "num", "ratio_table", "table"]


def num(x: float) -> str:
    """A number with three significant digits (thousands separated)."""
    if x is None or not math.isfinite(x):
        return "n/a"
    if abs(x) >= 1000:
        return f"{x:,.0f}"
    return f"{x:.3g}" if abs(x) >= 1 else f"{x:.3f}"


def capitalised(text: str) -> str:
    """``text`` with its first letter upper-case."""
    return text[0].upper() + text[1:]


def table(rows: Sequence[dict[str, Any]]) -> list[str]:
    """The lines of a table of rows (median, min, max, unit, samples); skipped rows say why."""
    out = ["| row | median | min | max | unit | samples |", "|---|---|---|---|---|---|"]
    for r in rows:
        if r.get("status") == "skipped":
            out.append(f"| {r['name']} | skipped: {r['reason']} | | | | |")
            continue
        out.append(
            f"| {r['name']} | {num(r['median'])} | {num(r['min'])} | {num(r['max'])} | "
            f"{r['unit']} | {r['samples']} |"
        )
    return out


def ratio_table(ratios: Sequence[dict[str, Any]]) -> list[str]:
    """The lines of a table of pairwise ratios, after a blank line; none for no ratios."""
    if not ratios:
        return []
    out = ["", "| ratio (pair by pair) | median | min | max |", "|---|---|---|---|"]
    for r in ratios:
        out.append(f"| {r['name']} | **{r['median']:.3g}** | {r['min']:.3g} | {r['max']:.3g} |")
    return out
