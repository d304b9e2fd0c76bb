"""What each failing learned claim of a report comes down to, read off the report's own numbers:
the agent-based model on the same starts, the budget study, the fields control and the gamma
comparison (:func:`attribute`)."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

__all__ = ["CAUSES", "attribute"]


#: What a failing learned claim can come down to (:func:`attribute`), as the report says it.
CAUSES = {
    "model": "the model itself: the agent-based model fails it too",
    "budget": "the training budget: it holds at the largest budget multiple",
    "fields": "the training fields: it holds when the C3a stages train on the paper's fields",
    "gamma": "gamma: it holds for more seeds at the paper's gamma = 1",
    "seeds": "the seeds' spread: it holds for some training seeds, not all",
    "learning": "what the agents learn: it fails with {tried} too",
    "unmeasured": "not measured: no budget study or control covers it",
}


def _rule_policy(policy: str) -> str | None:
    """The agent-based model's policy beside a learned one (3.2: one for every no-CoA case;
    3.1: none, its claims compare the two)."""
    if policy.startswith("learned, no CoA"):
        return "rule"
    if policy.startswith("learned, "):
        return "rule, " + policy.removeprefix("learned, ")
    return None


def attribute(report: Mapping[str, Any]) -> list[dict[str, Any]]:
    """What each failing learned claim of ``report`` (a ``report.json``) comes down to, from
    the numbers the report holds: ``causes``, keys of :data:`CAUSES`, every one the numbers
    show (the agent-based model failing it too, the largest budget multiple, the fields
    control or more seeds at gamma 1 holding it), else the seeds' spread when some seeds hold
    it, else what the agents learn when the studies ran and none of them moves it (``tried``:
    what was studied), else ``unmeasured``."""
    main = {(c["id"], c["policy"]): c for c in report.get("claims", [])}
    study = {(r["claim"], r["policy"]): r for r in report.get("budget_study", [])}
    gamma = {
        (r["claim"], r["policy"]): r for r in (report.get("gamma_study") or {}).get("claims", [])
    }
    seeds: dict[tuple[str, str], list[bool | None]] = {}
    for c in report.get("claims_by_seed", []):
        if c["train"].startswith("seed"):
            seeds.setdefault((c["id"], c["policy"]), []).append(c["holds"])
    out = []
    for (cid, policy), c in main.items():
        if not policy.startswith("learned") or c["holds"] is not False:
            continue
        held = seeds.get((cid, policy), [])
        causes = []
        rule = main.get((cid, _rule_policy(policy) or ""))
        if rule is not None and rule["holds"] is False:
            causes.append("model")
        row = study.get((cid, policy))
        tried = []
        if row is not None:
            scales = sorted(int(k[6:-1]) for k in row if k.startswith("holds_"))
            if scales and row[f"holds_{scales[-1]}x"] is True:
                causes.append("budget")
            if scales:
                tried.append(f"{scales[-1]}x the training budget")
            if row.get("control_paperfields") is True:
                causes.append("fields")
            if "control_paperfields" in row:
                tried.append("training on the paper's fields")
        g = gamma.get((cid, policy))
        if g is not None and g["holds_gamma1"] > g["holds_default"]:
            causes.append("gamma")
        if g is not None:
            tried.append("gamma = 1")
        if not causes:
            if any(h is True for h in held):
                causes.append("seeds")
            elif tried:
                causes.append("learning")
            else:
                causes.append("unmeasured")
        out.append(
            {
                "claim": cid,
                "policy": policy,
                "seeds_holding": sum(h is True for h in held),
                "seeds": len(held),
                "causes": causes,
                "tried": tried,
            }
        )
    return out
