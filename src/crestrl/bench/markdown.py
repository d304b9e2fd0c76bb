"""``bench.md``: the environment, then one table (and its ratios) per section, then the
summary keys."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from crestrl.bench.registry import REGISTRY
from crestrl.bench.tables import capitalised, num, ratio_table, table

__all__ = ["render_markdown"]


def _loads(values: Sequence[float] | None) -> str:
    return "n/a" if values is None else " / ".join(f"{v:.2f}" for v in values)


def render_markdown(result: dict[str, Any]) -> str:
    """``bench.md``: the environment, then one table (and its ratios) per section."""
    env = result["environment"]
    lines = [
        f"# crestrl bench ({result['level']})",
        "",
        f"crestrl {env['crestrl']}, Python {env['python']}, NumPy {env['numpy']}, "
        f"numba {env['numba']}, torch {env['torch'] or 'not installed'}, "
        f"Stable-Baselines3 {env['stable_baselines3'] or 'not installed'}; {env['cpu']}, "
        f"{env['cpu_count']} CPUs ({env['cpus_usable']} usable, {env['numba_threads_max']} "
        f"numba threads); load average (1, 5, 15 min) {_loads(env['load_average_start'])} at "
        f"the start, {_loads(env['load_average_end'])} at the end; {result['created']}, "
        f"{result['seconds']:.0f} s.",
        "",
        "Each row: median, min and max over its samples. Ratios are taken pair by pair from "
        "samples measured in alternation (A B A B), so drifts of the machine hit both sides.",
    ]
    for name, section in REGISTRY.items():
        sec = result["sections"][name]
        lines += ["", f"## {section.title}", ""]
        if sec.get("status") == "skipped":
            lines.append(f"Skipped: {sec['reason']}.")
            continue
        for key in ("case", "unit", "cells_case"):
            if key in sec:
                lines += [capitalised(sec[key]) + ".", ""]
        lines += table(sec["rows"])
        lines += ratio_table(sec.get("ratios", []))
        if section.markdown is not None:
            lines += section.markdown(sec, result)
    keys = [
        k
        for section in REGISTRY.values()
        for k in section.summary_keys
        if k != "env_steps_per_second"
    ]
    lines += ["", "## Summary", "", "| key | value |", "|---|---|"]
    for k in keys:
        v = result.get(k)
        if isinstance(v, dict):
            text = ", ".join(f"{a}: {num(b)}" for a, b in v.items())
        else:
            text = "null" if v is None else num(v)
        lines.append(f"| `{k}` | {text} |")
    return "\n".join(lines) + "\n"
