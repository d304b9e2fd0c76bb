"""``crestrl reproduce``: train what the targets need, run every case, decide every claim.

Each target writes ``DIR/<target>/`` with its PNG figures and the per-episode rows behind them
(CSV) and its claims (JSON); ``DIR/report.md`` and ``DIR/report.json`` put every claim beside
our numbers, for the learned policies and for the agent-based model on the same starts.
"""

from __future__ import annotations

import os
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from tqdm import tqdm

from crestrl.config import Config, load_config
from crestrl.errors import ConfigError, CrestrlError
from crestrl.experiments.simulate import SimulationResult
from crestrl.io import atomic
from crestrl.io.rundir import check_can_write
from crestrl.reproduce import claims as cl
from crestrl.reproduce.cases import (
    CONTACT_FACTOR,
    PolicyFactory,
    arrival_rows,
    direction_rows,
    episode_rows,
    leaderless_rows,
    learned_factory,
    remove_leaders,
    rule_factory,
    run_episodes,
)
from crestrl.reproduce.figures import figure_5, figure_6
from crestrl.reproduce.planning import (
    BUDGETS,
    START_KINDS,
    TARGETS,
    Budget,
    stages_for,
    train_stages,
)
from crestrl.reproduce.report import Claim, claim, jsonable, report_md, write_rows
from crestrl.reproduce.videos import videos

__all__ = ["fig4_and_s1", "fig5", "fig6", "reproduce"]


# ---- 3.1


def fig4_and_s1(
    run: Path, out: Path, budget: Budget, seed: int, targets: Sequence[str]
) -> list[Claim]:
    """Fig. 4 and S1 (3.1): evaluate the single-leader run ``run`` against the agent-based model;
    the claims.
    """
    from crestrl.experiments.evaluate import (
        DIRECTION_ARRAYS,
        arrival_comparison,
        direction_errors,
        write_evaluation_figures,
        write_evaluation_tables,
    )
    from crestrl.training.trainer import load_agents

    cfg = load_config(run / "config.toml")
    agents = load_agents(run)
    target = cfg.train.use_target_actor
    result: dict[str, Any] = dict(direction_errors(cfg, agents["leader"], target=target))
    bar = tqdm(total=budget.s1_episodes, desc="3.1 arrivals", unit="ep")
    with bar:
        result.update(
            arrival_comparison(
                cfg,
                agents,
                budget.s1_episodes,
                seed,
                target=target,
                progress=lambda k, ep: bar.update(1),
            )
        )
    summary = {k: v for k, v in result.items() if k not in DIRECTION_ARRAYS}
    claims: list[Claim] = []
    for t in ("fig4", "figS1"):
        if t in targets:
            (out / t).mkdir(parents=True, exist_ok=True)
    if "fig4" in targets:
        d = out / "fig4"
        write_evaluation_tables({k: result[k] for k in DIRECTION_ARRAYS}, d)
        atomic.write_json(
            d / "directions.json", {k: v for k, v in summary.items() if "direction" in k}
        )
        write_evaluation_figures(result, d, which=("fig4",))
        extra = {
            "interior_deg": summary["direction_error_interior_deg"],
            "near_wall_deg": summary["direction_error_near_wall_deg"],
            "vs_straight_line_deg": summary["direction_error_straight_deg"],
        }
        claims.append(claim(cl.directions(direction_rows(result)), "learned", extra))
    if "figS1" in targets:
        d = out / "figS1"
        write_evaluation_tables(summary, d)
        atomic.write_json(
            d / "arrivals.json",
            {k: v for k, v in summary.items() if "arrival_steps" not in k or "mean" in k},
        )
        write_evaluation_figures(summary, d, which=("figS1",))
        starts = arrival_rows(summary)
        claims.append(claim(cl.arrival_paper(starts), "learned vs rule"))
        claims.append(claim(cl.arrival_equivalent(starts), "learned vs rule"))
    return claims


# ---- 3.2


def _policies(runs: dict[str, Path] | None, cfg: Config, scen: str) -> list[tuple[str, Any]]:
    policies: list[tuple[str, PolicyFactory]] = [("rule", rule_factory)]
    if runs is not None:
        policies.insert(0, ("learned", learned_factory(cfg, runs[scen])))
    return policies


def fig5(
    runs: dict[str, Path] | None, out: Path, budget: Budget, seed: int
) -> tuple[list[Claim], dict[str, SimulationResult]]:
    """Fig. 5 (3.2): CIL and CoA from the same starts, learned and rule-driven; the claims and
    results.
    """
    d = out / "fig5"
    d.mkdir(parents=True, exist_ok=True)
    cases = {"cil": "leaders_cil", "coa": "leaders_coa"}
    rows: list[dict[str, Any]] = []
    results: dict[str, SimulationResult] = {}
    configs: dict[str, Config] = {}
    for case, scen in cases.items():
        cfg = load_config(scen, [f"episode.max_steps={budget.max_steps_32}"]).replace(seed=seed)
        configs[case] = cfg
        for pol, factory in _policies(runs, cfg, scen):
            res = run_episodes(cfg, factory, budget.episodes_32, seed, f"3.2 {case} {pol}")
            results[f"{case}/{pol}"] = res
            rows.extend(episode_rows(res, cfg, case=case, policy=pol))
    write_rows(d / "episodes.csv", rows)
    claims: list[Claim] = []
    for pol in ("learned", "rule"):
        cil = [r for r in rows if r["case"] == "cil" and r["policy"] == pol]
        coa = [r for r in rows if r["case"] == "coa" and r["policy"] == pol]
        if not cil:
            continue
        claims.append(claim(cl.slower_with_coa(cil, coa, budget.max_steps_32), pol))
        claims.append(claim(cl.cluster_with_coa(cil, coa), pol))
        claims.append(claim(cl.arrive_32(cil, coa), pol))
    atomic.write_json(d / "claims.json", [c.as_json() for c in claims])
    figure_5(results, rows, configs, d)
    return claims, results


# ---- 3.3


def fig6(
    runs: dict[str, Path] | None, out: Path, budget: Budget, seed: int
) -> tuple[list[Claim], dict[str, SimulationResult]]:
    """Fig. 6 and the causal control: every start run again with its leaders removed."""
    d = out / "fig6"
    d.mkdir(parents=True, exist_ok=True)
    rules = {"paper": "leaders_followers", "leader_c3a": "leaders_followers_leader_c3a"}
    rows: list[dict[str, Any]] = []
    removed: list[dict[str, Any]] = []
    results: dict[str, SimulationResult] = {}
    configs: dict[str, Config] = {}
    n = budget.episodes_33_per_kind
    for rule, scen in rules.items():
        for kind, sets in START_KINDS.items():
            cfg = load_config(scen, [*sets, f"episode.max_steps={budget.max_steps_33}"])
            cfg = cfg.replace(seed=seed)
            configs[f"{rule}/{kind}"] = cfg
            for pol, factory in _policies(runs, cfg, scen):
                res = run_episodes(cfg, factory, n, seed, f"3.3 {rule} {kind} {pol}")
                results[f"{rule}/{kind}/{pol}"] = res
                rows.extend(episode_rows(res, cfg, rule=rule, kind=kind, policy=pol))
                res = run_episodes(
                    cfg,
                    factory,
                    n,
                    seed,
                    f"3.3 {rule} {kind} {pol}, no leaders",
                    edit_start=remove_leaders,
                )
                removed.extend(leaderless_rows(res, cfg, rule=rule, kind=kind, policy=pol))
    write_rows(d / "episodes.csv", rows)
    write_rows(d / "leaders_removed.csv", removed)
    claims: list[Claim] = []
    for pol in ("learned", "rule"):
        for rule in rules:
            sel = [r for r in rows if r["policy"] == pol and r["rule"] == rule]
            if not sel:
                continue
            without = [r for r in removed if r["policy"] == pol and r["rule"] == rule]
            label = (
                "paper's follower rule"
                if rule == "paper"
                else "followers sense leader C3a (option)"
            )
            who = f"{pol}, {label}"
            claims.append(claim(cl.leaders_guide(sel, without), who))
            claims.append(claim(cl.group_early(sel, CONTACT_FACTOR), who))
            claims.append(claim(cl.leaders_arrive(sel, budget.max_steps_33), who))
            claims.append(claim(cl.all_arrive(sel, budget.max_steps_33), who))
    atomic.write_json(d / "claims.json", [c.as_json() for c in claims])
    figure_6(results, rows, configs, d)
    return claims, results


# ---- the command


def _relative(run: Path, out: Path) -> str:
    """A run directory as the report names it: relative to ``out`` (where it can be)."""
    try:
        return os.path.relpath(run.resolve(), out.resolve())
    except ValueError:  # another drive (Windows)
        return str(run)


def reproduce(
    targets: Sequence[str],
    out: Path,
    *,
    quick: bool = False,
    runs: dict[str, Path] | None = None,
    seed: int = 2024,
    force: bool = False,
    learned: bool = True,
) -> dict[str, Any]:
    """Run ``targets`` into ``out`` and write ``report.md`` / ``report.json``; see the module."""
    targets = list(TARGETS) if "all" in targets else [t for t in TARGETS if t in targets]
    if not targets:
        raise ConfigError(f"choose targets from {', '.join((*TARGETS, 'all'))}")
    check_can_write(out, force=force, hold=True)  # out stays locked until the process exits
    out.mkdir(parents=True, exist_ok=True)
    budget = BUDGETS["quick" if quick else "full"]
    t0 = time.perf_counter()
    notes: list[str] = []

    def log(msg: str) -> None:
        notes.append(msg)
        tqdm.write(msg)

    given = dict(runs or {})
    needed = stages_for(targets, given) if learned else []
    trained = train_stages(needed, out, budget, seed, given, log) if needed else {}
    claims: list[Claim] = []
    figures: list[Path] = []
    if "fig4" in targets or "figS1" in targets:
        if "single_leader" not in trained:
            raise CrestrlError("fig4 and figS1 evaluate a trained single_leader run")
        claims += fig4_and_s1(trained["single_leader"], out, budget, seed, targets)
    # Evaluation looks runs up by scenario; the stage names of the evaluated runs are theirs.
    scen_runs = dict(trained) if learned else None
    if "fig5" in targets:
        claims += fig5(scen_runs, out, budget, seed)[0]
    if "fig6" in targets:
        claims += fig6(scen_runs, out, budget, seed)[0]
    if "videos" in targets:
        figures += videos(scen_runs, out, budget, seed)
    pngs = sorted(p for t in targets for p in (out / t).glob("*.png"))
    figures = pngs + figures
    meta = {
        "budget": budget.name,
        "seed": seed,
        "targets": targets,
        "runs": {k: _relative(v, out) for k, v in trained.items()},
        "wall_minutes": (time.perf_counter() - t0) / 60,
        "log": notes,
    }
    report = {
        **meta,
        "claims": [c.as_json() for c in claims],
        "figures": [str(p.relative_to(out)) for p in figures],
    }
    atomic.write_json(out / "report.json", jsonable(report))
    atomic.write_text(out / "report.md", report_md(claims, figures, out, meta))
    return report
