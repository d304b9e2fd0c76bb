"""The cheap C3a schemes against the paper's fields (docs/model/cheap-fields.md 2.18).

* ``directions``: agent-based 3.2 (leaders_coa) and 3.3 (leaders_followers) episodes recorded
  on the paper's fields and replayed on each scheme: the angle between the sensed C3a
  gradients (mean, 95th percentile; all cells, leaders, followers), the fraction of cell-steps
  where exactly one side has no cue, and the cost per world step of the fields (advance and
  sensing, one thread), schemes timed side by side on the same frames.
* ``claims32`` / ``claims33``: the agent-based episodes of ``crestrl reproduce`` (same seed,
  same starts) run on the declared fields: the per-episode collective metrics against the
  paper's fields and the verdict of every agent-based claim.

Prints one JSON object. Usage::

    python benchmarks/c3a_schemes.py directions --episodes 6 --steps 800
    python benchmarks/c3a_schemes.py claims32 --episodes 50
    python benchmarks/c3a_schemes.py claims33 --episodes 13 --fields window
    python benchmarks/c3a_schemes.py claims33 --episodes 6 --control-steps 2000 \\
        --paper-rows OUT/fig6   # the agent-based rows of a reproduce output as the paper's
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

from crestrl.config import Config, load_config
from crestrl.experiments.fidelity import compare, record, replay
from crestrl.experiments.simulate import simulate
from crestrl.reproduce import claims as cl
from crestrl.reproduce.cases import (
    CONTACT_FACTOR,
    episode_rows,
    leaderless_rows,
    remove_leaders,
    rule_factory,
)
from crestrl.reproduce.planning import START_KINDS
from crestrl.reproduce.report import read_rows

#: The schemes compared with the paper's fields: name -> c3a overrides.
SCHEMES: dict[str, list[str]] = {
    "coarse": ["c3a.scheme=coarse"],
    "window": ["c3a.scheme=window"],
    "window, half-width 8": ["c3a.scheme=window", "c3a.window_half_width=8"],
    "window, coarse 0.2 / 13 substeps": [
        "c3a.scheme=window",
        "c3a.coarse_spacing=0.2",
        "c3a.coarse_substeps=13",
    ],
}
SEED = 2024  # the seed of docs/results
METRICS = ("steps_to_90pct", "nearest_neighbour_distance", "clusters", "arrived")


def _timed_replay(cfg: Config, rec: Any) -> tuple[Any, float]:
    t0 = time.perf_counter()
    got = replay(cfg, rec)
    steps = int(rec.stepped.sum())
    return got, 1e3 * (time.perf_counter() - t0) / steps


def directions(episodes: int, steps: int) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for scenario in ("leaders_coa", "leaders_followers"):
        base = load_config(scenario)
        rec = record(base, episodes, SEED, steps)
        nl = base.leaders.count
        leaders = np.arange(base.n_cells) < nl
        _, paper_ms = _timed_replay(base, rec)
        rows: dict[str, Any] = {"paper": {"ms_per_world_step": paper_ms}}
        for name, sets in SCHEMES.items():
            got, ms = _timed_replay(load_config(scenario, sets), rec)
            rows[name] = {
                "ms_per_world_step": ms,
                "cost_ratio": paper_ms / ms,
                "all": compare(rec, got),
                "leaders": compare(rec, got, leaders),
            }
            if base.followers.count:
                rows[name]["followers"] = compare(rec, got, ~leaders)
        out[scenario] = {"episodes": episodes, "steps": int(rec.positions.shape[0]), **rows}
    return out


def _diffs(paper: list[dict[str, Any]], cheap: list[dict[str, Any]]) -> dict[str, Any]:
    """Per-episode differences cheap - paper of the collective metrics on shared starts."""
    out: dict[str, Any] = {}
    for key in METRICS:
        pairs = [
            (p[key], c[key])
            for p, c in zip(paper, cheap, strict=True)
            if p.get(key) is not None and c.get(key) is not None
        ]
        d = np.array([c - p for p, c in pairs], dtype=float)
        out[key] = {
            "paper_mean": float(np.mean([p for p, _ in pairs])) if pairs else None,
            "cheap_mean": float(np.mean([c for _, c in pairs])) if pairs else None,
            "mean_diff": float(d.mean()) if d.size else None,
            "mean_abs_diff": float(np.abs(d).mean()) if d.size else None,
            "episodes": len(pairs),
        }
    return out


def _run(cfg: Config, n: int, fields: str, **kw: Any) -> Any:
    return simulate(
        cfg,
        rule_factory,
        n,
        SEED,
        save_trajectories=n,
        batch=min(n, 32),
        c3a_fields="paper" if fields == "paper" else "declared",
        **kw,
    )


def _verdict(v: cl.Verdict) -> dict[str, Any]:
    return {"holds": v.holds, "summary": v.summary}


def claims32(episodes: int, fields: list[str]) -> dict[str, Any]:
    sets = ["episode.max_steps=1500"]
    cil_cfg = load_config("leaders_cil", sets).replace(seed=SEED)
    cil = episode_rows(_run(cil_cfg, episodes, "paper"), cil_cfg, case="cil", policy="rule")
    out: dict[str, Any] = {}
    rows: dict[str, list[dict[str, Any]]] = {}
    for name in ["paper", *fields]:
        extra = [] if name == "paper" else SCHEMES[name]
        cfg = load_config("leaders_coa", [*sets, *extra]).replace(seed=SEED)
        t0 = time.perf_counter()
        rows[name] = episode_rows(_run(cfg, episodes, name), cfg, case="coa", policy="rule")
        out[name] = {
            "seconds": time.perf_counter() - t0,
            "slower_with_coa": _verdict(cl.slower_with_coa(cil, rows[name], 1500)),
            "cluster_with_coa": _verdict(cl.cluster_with_coa(cil, rows[name])),
            "arrive_32": _verdict(cl.arrive_32(cil, rows[name])),
        }
        if name != "paper":
            out[name]["metrics_vs_paper"] = _diffs(rows["paper"], rows[name])
    return out


def _csv_rows(path: Path) -> list[dict[str, Any]]:
    """The agent-based, paper's-rule rows of a reproduce CSV, with numbers as numbers."""

    rows = read_rows(path)
    return [r for r in rows if r["policy"] == "rule" and r["rule"] == "paper"]


def claims33(
    episodes: int,
    fields: list[str],
    max_steps: int,
    control_steps: int | None = None,
    paper_rows: Path | None = None,
) -> dict[str, Any]:
    """The agent-based 3.3 claims on each scheme; ``control_steps``: the causal control's
    horizon (None: ``max_steps``); ``paper_rows``: the fig6 directory of a reproduce output
    whose agent-based rows stand for the paper's fields (same seed, episodes and caps)."""
    out: dict[str, Any] = {}
    horizon = max_steps if control_steps is None else control_steps

    def verdicts(rows: list[dict[str, Any]], removed: list[dict[str, Any]]) -> dict[str, Any]:
        return {
            "leaders_guide": _verdict(cl.leaders_guide(rows, removed)),
            "group_early": _verdict(cl.group_early(rows, CONTACT_FACTOR)),
            "leaders_arrive": _verdict(cl.leaders_arrive(rows, max_steps)),
            "all_arrive": _verdict(cl.all_arrive(rows, max_steps)),
            "rows": rows,
        }

    if paper_rows is not None:
        rows = _csv_rows(paper_rows / "episodes.csv")
        removed = _csv_rows(paper_rows / "leaders_removed.csv")
        out["paper"] = {"seconds": None, "from": str(paper_rows), **verdicts(rows, removed)}
    for name in fields:
        if name == "paper" and paper_rows is not None:
            continue
        extra = [] if name == "paper" else SCHEMES[name]
        rows, removed = [], []
        t0 = time.perf_counter()
        for kind, kind_sets in START_KINDS.items():
            sets = [*kind_sets, *extra]
            cfg = load_config(
                "leaders_followers", [*sets, f"episode.max_steps={max_steps}"]
            ).replace(seed=SEED)
            res = _run(cfg, episodes, name)
            rows.extend(episode_rows(res, cfg, horizon, rule="paper", kind=kind, policy="rule"))
            short = load_config(
                "leaders_followers", [*sets, f"episode.max_steps={horizon}"]
            ).replace(seed=SEED)
            res = _run(short, episodes, name, edit_start=remove_leaders)
            removed.extend(leaderless_rows(res, cfg, rule="paper", kind=kind, policy="rule"))
        out[name] = {"seconds": time.perf_counter() - t0, **verdicts(rows, removed)}
    if "paper" in out:
        for name in out:
            if name != "paper":
                out[name]["metrics_vs_paper"] = _diffs(out["paper"]["rows"], out[name]["rows"])
    return out


def main(argv: list[str]) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("what", choices=("directions", "claims32", "claims33"))
    p.add_argument("--episodes", type=int, default=6)
    p.add_argument("--steps", type=int, default=800)
    p.add_argument("--max-steps", type=int, default=6000)
    p.add_argument("--fields", default="window", help="comma-separated schemes (and 'paper')")
    p.add_argument("--control-steps", type=int, default=None, help="3.3 control horizon")
    p.add_argument(
        "--paper-rows", type=Path, default=None, help="fig6/ of a reproduce output: its rows"
    )
    args = p.parse_args(argv)
    numba.set_num_threads(1)
    fields = [f for f in args.fields.split(",") if f]
    if args.what == "directions":
        result = directions(args.episodes, args.steps)
    elif args.what == "claims32":
        result = claims32(args.episodes, [f for f in fields if f != "paper"])
    else:
        result = claims33(
            args.episodes, fields, args.max_steps, args.control_steps, args.paper_rows
        )
    print(json.dumps(result, indent=1, default=float))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
