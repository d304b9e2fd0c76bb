"""What ``arrival.chain_max_distance`` changes in the agent-based 3.3 verdicts of the report.

The agent-based model under the paper's follower rule (``leaders_followers``), on the report's
starts (seed 2024, the four kinds of start of :data:`crestrl.reproduce.planning.START_KINDS`,
episodes 0..N-1 of each; the full budget has N = 6), its cap (6,000 steps) and its control
horizon (2,000), on the paper's C3a fields, decided by the report's own claim function
(:func:`crestrl.reproduce.run.verdicts_33`) at each limit.

The limit 0 (today's default) is not run again unless asked: its rows are those kept in
``docs/results/fig6`` (the same starts). The leaders-removed control is kept too when no
follower arrived in it: the limit only acts once a cell has arrived, so a control without any
arrival is the same at every limit (checked; the control is run otherwise).

Prints one JSON object. Usage::

    python benchmarks/chain_arrival.py time --steps 300        # seconds per world step
    python benchmarks/chain_arrival.py verdicts --per-kind 2 --limits 0,0.5,1,2 \\
        --out docs/results/where_claims_hold/chain_arrival.json
    python benchmarks/chain_arrival.py verdicts --per-kind 2 --limits 0,0.5 --rerun-default
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any

import numba
import numpy as np

from crestrl.config import load_config
from crestrl.reproduce.cases import (
    CaseSpec,
    episode_rows,
    leaderless_rows,
    remove_leaders,
    rule_factory,
    run_cases,
)
from crestrl.reproduce.planning import BUDGETS, START_KINDS
from crestrl.reproduce.report import read_rows
from crestrl.reproduce.run import verdicts_33

ROOT = Path(__file__).resolve().parents[1]
KEPT = ROOT / "docs" / "results" / "fig6"
SEED = 2024  # the report's root seed (docs/results/README.md)
SCENARIO = "leaders_followers"  # the paper's follower rule
#: The placode centres' height in leaders_followers (top row, box 10, placode diameter 0.5).
ROW_Y = 9.75


def _close(a: Any, b: Any) -> bool:
    """Equal as the CSV keeps them: None and NaN alike (an empty cell), floats to 1e-12."""
    a, b = (None if isinstance(x, float) and np.isnan(x) else x for x in (a, b))
    if isinstance(a, float) or isinstance(b, float):
        if a is None or b is None:
            return a is None and b is None
        return bool(np.isclose(float(a), float(b), rtol=1e-12, atol=1e-12, equal_nan=True))
    return bool(a == b)


def _mean_of(rows: list[dict[str, Any]], kind: str, key: str) -> float:
    return float(np.mean([float(r[key]) for r in rows if r["kind"] == kind]))


def kept_rows(name: str, per_kind: int) -> list[dict[str, Any]]:
    """The report's agent-based, paper's-rule rows of ``fig6/<name>``, episodes < per_kind."""
    rows = read_rows(KEPT / name)
    return [
        r
        for r in rows
        if r["policy"] == "rule" and r["rule"] == "paper" and int(r["episode"]) < per_kind
    ]


def _sets(kind: str, limit: float, steps: int) -> list[str]:
    return [*START_KINDS[kind], f"episode.max_steps={steps}", f"arrival.chain_max_distance={limit}"]


def run_limit(limit: float, per_kind: int, control: bool) -> dict[str, Any]:
    """Rows with leaders (and, with ``control``, without) of every kind at ``limit``."""
    b = BUDGETS["full"]
    rows: list[dict[str, Any]] = []
    removed: list[dict[str, Any]] = []
    heights: list[float] = []
    depth_over: dict[str, int] = {"0.55": 0, "1.05": 0, "1.55": 0, "2.05": 0}
    t0 = time.perf_counter()
    steps = 0
    for kind in START_KINDS:
        cfg = load_config(SCENARIO, _sets(kind, limit, b.max_steps_33)).replace(seed=SEED)
        labels = {"rule": "paper", "kind": kind, "policy": "rule", "train": ""}
        (res,) = run_cases(cfg, [CaseSpec(rule_factory, per_kind, SEED)], kind, progress=False)
        rows.extend(episode_rows(res, cfg, b.control_33, **labels))
        for ep in res.episodes:
            steps += ep.steps
            for y in ep.arrival_heights:
                if y is not None:
                    heights.append(float(y))
                    for d in depth_over:
                        depth_over[d] += int(ROW_Y - y > float(d))
        if control:
            short = load_config(SCENARIO, _sets(kind, limit, b.control_33)).replace(seed=SEED)
            spec = CaseSpec(rule_factory, per_kind, SEED, edit_start=remove_leaders)
            (res_wo,) = run_cases(short, [spec], kind + " control", progress=False)
            removed.extend(leaderless_rows(res_wo, cfg, **labels))
    return {
        "rows": rows,
        "removed": removed,
        "seconds": time.perf_counter() - t0,
        "world_steps": steps,
        "arrivals": len(heights),
        "lowest_arrival_height": min(heights) if heights else None,
        "arrivals_deeper_than": depth_over,
    }


def verdicts(limits: list[float], per_kind: int, rerun_default: bool) -> dict[str, Any]:
    """The four 3.3 verdicts at each limit (0: the kept rows unless ``rerun_default``)."""
    b = BUDGETS["full"]
    kept = kept_rows("episodes.csv", per_kind)
    kept_removed = kept_rows("leaders_removed.csv", per_kind)
    quiet_control = all(r["follower_arrived_fraction"] == 0 for r in kept_removed)
    out: dict[str, Any] = {
        "scenario": SCENARIO,
        "seed": SEED,
        "starts": f"episodes 0..{per_kind - 1} of each of {', '.join(START_KINDS)}",
        "max_steps": b.max_steps_33,
        "control_steps": b.control_33,
        "control_without_arrivals": quiet_control,
        "limits": {},
    }
    for limit in limits:
        if limit == 0 and not rerun_default:
            run = {"rows": kept, "removed": kept_removed, "seconds": None, "from": "fig6 rows"}
        else:
            run = run_limit(limit, per_kind, control=not quiet_control)
            # episodes whose every kept column is the same as at the default (the kept rows)
            run["episodes_as_default"] = sum(
                all(_close(r.get(k), d[k]) for k in d if k != "train")
                for r, d in zip(run["rows"], kept, strict=True)
            )
        removed = run["removed"] or kept_removed
        found = verdicts_33(run["rows"], removed, b.max_steps_33)
        entry = {k: v for k, v in run.items() if k not in ("rows", "removed")}
        entry["verdicts"] = {v.claim: {"holds": v.holds, "summary": v.summary} for v in found}
        entry["leaders_all_arrived_by_kind"] = {
            kind: _mean_of(run["rows"], kind, "leaders_all_arrived") for kind in START_KINDS
        }
        out["limits"][f"{limit:g}"] = entry
        print(f"limit {limit:g}: {json.dumps(entry['verdicts'])}", file=sys.stderr, flush=True)
    return out


def time_one(steps: int) -> dict[str, Any]:
    """One mixed start of the paper's rule for ``steps`` steps: seconds per world step."""
    cfg = load_config(SCENARIO, _sets("mixed", 0.0, steps)).replace(seed=SEED)
    run_cases(cfg, [CaseSpec(rule_factory, 1, SEED)], "warm-up", progress=False)  # compile
    t0 = time.perf_counter()
    (res,) = run_cases(cfg, [CaseSpec(rule_factory, 1, SEED)], "timed", progress=False)
    seconds = time.perf_counter() - t0
    n = res.episodes[0].steps
    return {"steps": n, "seconds": seconds, "seconds_per_world_step": seconds / n}


def main(argv: list[str]) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("what", choices=("time", "verdicts"))
    p.add_argument("--steps", type=int, default=300)
    p.add_argument("--per-kind", type=int, default=2, help="episodes per kind of start (6: all)")
    p.add_argument("--limits", default="0,0.5,1,2")
    p.add_argument("--rerun-default", action="store_true", help="run limit 0 again too")
    p.add_argument(
        "--out",
        type=Path,
        default=None,
        help="also write the JSON there (the page on where the claims hold reads "
        "docs/results/where_claims_hold/chain_arrival.json)",
    )
    args = p.parse_args(argv)
    numba.set_num_threads(1)
    if args.what == "time":
        result = time_one(args.steps)
    else:
        limits = [float(x) for x in args.limits.split(",") if x]
        result = verdicts(limits, args.per_kind, args.rerun_default)
    text = json.dumps(result, indent=1)
    print(text)
    if args.out is not None:
        args.out.write_text(text + "\n", encoding="utf-8")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
