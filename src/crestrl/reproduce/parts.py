"""The evaluated parts of ``crestrl reproduce``: the 3.2 and 3.3 episodes of one set of runs
(the agent-based model, a training seed, a budget multiple, a control) as per-episode rows,
and how each part is kept in ``DIR/parts`` and reused by a later invocation.

What makes a part's rows lives here and in what it imports (:mod:`~crestrl.reproduce.cases`,
:mod:`~crestrl.reproduce.planning`, the world, the policies); the claims decided from the
rows, the report, its pages and figures, and the command that ties them together
(:mod:`~crestrl.reproduce.run`) do not: a change to them keeps every part (:data:`PRESENTATION`,
tested).
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import json
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from crestrl.config import Config, load_config
from crestrl.experiments.simulate import SimulationResult
from crestrl.io import atomic
from crestrl.reproduce.cases import (
    CaseSpec,
    PolicyFactory,
    episode_rows,
    leaderless_rows,
    learned_factory,
    remove_leaders,
    rule_factory,
    run_cases,
)
from crestrl.reproduce.planning import START_KINDS, Budget

__all__ = [
    "PARTS",
    "PRESENTATION",
    "RULES",
    "evaluated_part",
    "part_key",
    "rows_32",
    "rows_33",
]


# ---- the rows of a part


def rows_32(
    runs: dict[str, Path] | None,
    train: str,
    budget: Budget,
    seed: int,
    *,
    with_31: bool = True,
) -> tuple[list[dict[str, Any]], dict[str, SimulationResult], dict[str, Config]]:
    """Episodes of 3.2 for one set of runs (None: the agent-based model), labelled ``train``.

    Cases: ``cil`` (no CoA), ``coa`` and, for learned runs with ``with_31``, ``cil_31``: the
    no-CoA case driven by the 3.1 network unchanged (the paper's)."""
    cases = {"cil": "leaders_cil", "coa": "leaders_coa"}
    pol = "rule" if runs is None else "learned"
    rows: list[dict[str, Any]] = []
    results: dict[str, SimulationResult] = {}
    configs: dict[str, Config] = {}
    todo: list[tuple[str, PolicyFactory]] = []
    for case, scen in cases.items():
        cfg = load_config(scen, [f"episode.max_steps={budget.max_steps_32}"]).replace(seed=seed)
        configs[case] = cfg
        factory = rule_factory if runs is None else learned_factory(cfg, runs[scen])
        todo.append((case, factory))
        if case == "cil" and runs is not None and with_31:
            todo.append(("cil_31", learned_factory(cfg, runs["single_leader"])))
    # the cases that share a config run together, as worlds of one batched world
    for key, cfg in configs.items():
        group = [(case, f) for case, f in todo if ("cil" if case == "cil_31" else case) == key]
        specs = [CaseSpec(f, budget.episodes_32, seed) for _, f in group]
        names = " + ".join(case for case, _ in group)
        for (case, _), res in zip(
            group, run_cases(cfg, specs, f"3.2 {names} {pol} {train}"), strict=True
        ):
            results[f"{case}/{pol}"] = res
            rows.extend(episode_rows(res, cfg, case=case, policy=pol, train=train))
    return rows, results, configs


#: The follower rules of 3.3 and the scenario of each: the paper's, and followers that sense
#: only leader-made C3a (an option, docs/model/collective.md 2.10).
RULES = {"paper": "leaders_followers", "leader_c3a": "leaders_followers_leader_c3a"}


def rows_33(
    runs: dict[str, Path] | None, train: str, budget: Budget, seed: int
) -> tuple[
    list[dict[str, Any]], list[dict[str, Any]], dict[str, SimulationResult], dict[str, Config]
]:
    """Episodes of 3.3 for one set of runs (None: the agent-based model), with the causal
    control: every start run again with its leaders removed."""
    pol = "rule" if runs is None else "learned"
    rows: list[dict[str, Any]] = []
    removed: list[dict[str, Any]] = []
    results: dict[str, SimulationResult] = {}
    configs: dict[str, Config] = {}
    n = budget.episodes_33_per_kind
    horizon = budget.control_33
    for rule, scen in RULES.items():
        for kind, sets in START_KINDS.items():
            cfg = load_config(scen, [*sets, f"episode.max_steps={budget.max_steps_33}"])
            cfg = cfg.replace(seed=seed)
            configs[f"{rule}/{kind}"] = cfg
            factory = rule_factory if runs is None else learned_factory(cfg, runs[scen])
            labels = {"rule": rule, "kind": kind, "policy": pol, "train": train}
            desc = f"3.3 {rule} {kind} {pol} {train}"
            with_leaders = CaseSpec(factory, n, seed)
            control = CaseSpec(factory, n, seed, edit_start=remove_leaders)
            if horizon == budget.max_steps_33:
                # with and without leaders on the same starts, as worlds of one batched world
                res, res_removed = run_cases(cfg, [with_leaders, control], desc)
            else:
                # the control stops at the step where the followers' progress is compared
                (res,) = run_cases(cfg, [with_leaders], desc)
                short = load_config(scen, [*sets, f"episode.max_steps={horizon}"])
                (res_removed,) = run_cases(short.replace(seed=seed), [control], desc + " control")
            results[f"{rule}/{kind}/{pol}"] = res
            rows.extend(episode_rows(res, cfg, horizon, **labels))
            removed.extend(leaderless_rows(res_removed, cfg, **labels))
    return rows, removed, results, configs


# ---- how a part is kept


#: Where each evaluated part (the 3.2 or 3.3 episodes of one set of runs) is kept in DIR.
PARTS = "parts"


#: What only presents episodes already run (claims, reports, pages, figures, videos) or
#: fronts them (commands, benchmarks, integrations): a part's rows do not depend on it, so a
#: change there reuses the parts (what runs the episodes imports none of it; tested).
PRESENTATION = (
    "reproduce/attribution.py",
    "reproduce/claims.py",
    "reproduce/claims_page.py",
    "reproduce/figures.py",
    "reproduce/mapping.py",
    "reproduce/report.py",
    "reproduce/report_page.py",
    "reproduce/run.py",
    "reproduce/stats.py",
    "reproduce/videos.py",
    "bench/",
    "commands/",
    "drawing/",
    "integrations/",
    "cli.py",
    "__main__.py",
    "pretrained/",
)


@functools.cache
def _code_digest(root: Path | None = None) -> str:
    """sha256 of crestrl's Python sources and bundled configs but :data:`PRESENTATION`: a part
    evaluated by other code is evaluated again."""
    root = Path(__file__).resolve().parents[1] if root is None else root
    h = hashlib.sha256()
    for p in sorted([*root.rglob("*.py"), *root.rglob("*.toml")]):
        rel = p.relative_to(root).as_posix()
        if rel.startswith(PRESENTATION):
            continue
        h.update(rel.encode() + b"\0" + p.read_bytes() + b"\0")
    return h.hexdigest()


def _run_digest(run: Path) -> str:
    """sha256 of what a learned policy is read from: the run's config and final networks, or
    every file of an actor directory."""
    src = run / "final" if (run / "final").is_dir() else run
    files = [run / "config.toml", *sorted(p for p in src.iterdir() if p.is_file())]
    h = hashlib.sha256()
    for p in files:
        if p.is_file():
            h.update(p.name.encode() + b"\0" + p.read_bytes() + b"\0")
    return h.hexdigest()


def part_key(name: str, runs: dict[str, Path] | None, budget: Budget, seed: int) -> str:
    """What decides a part's episodes: its name, the policies, the budget, the starts' seed and
    the code."""
    spec = {
        "part": name,
        "runs": None if runs is None else {k: _run_digest(v) for k, v in sorted(runs.items())},
        "budget": dataclasses.asdict(budget),
        "seed": seed,
        "code": _code_digest(),
    }
    return hashlib.sha256(json.dumps(spec, sort_keys=True, default=str).encode()).hexdigest()


def _plain(value: Any) -> Any:
    """NumPy scalars as the Python values JSON holds."""
    return value.item() if hasattr(value, "item") else str(value)


def _load_part(
    d: Path, key: str
) -> tuple[list, list, dict[str, SimulationResult], float | None] | None:
    """The part kept in ``d`` if it was evaluated under ``key``, else None; last the seconds
    its evaluation took (None for a part kept before they were recorded)."""
    from crestrl.experiments.simulate import EpisodeResult
    from crestrl.io.trajectory import load_npz

    try:
        data = json.loads((d / "part.json").read_text(encoding="utf-8"))
        if data.get("key") != key:
            return None
        first = {}
        for i, (res_key, ep) in enumerate(data["first"].items()):
            traj = load_npz(d / f"first_{i}.npz")
            first[res_key] = SimulationResult(episodes=[EpisodeResult(**ep, trajectory=traj)])
        seconds = data.get("seconds")
        return data["rows"], data["removed"], first, None if seconds is None else float(seconds)
    except (OSError, ValueError, KeyError, TypeError):
        return None


def _save_part(
    d: Path,
    key: str,
    rows: list,
    removed: list,
    results: dict[str, SimulationResult],
    seconds: float,
) -> None:
    """Keep a part: its rows and, for the figures, the first episode of every case."""
    from crestrl.io.trajectory import save_npz

    d.mkdir(parents=True, exist_ok=True)
    (d / "part.json").unlink(missing_ok=True)  # written last: a part is whole or absent
    first = {}
    for i, (res_key, res) in enumerate(results.items()):
        ep = res.episodes[0]
        assert ep.trajectory is not None
        save_npz(ep.trajectory, d / f"first_{i}.npz")
        first[res_key] = {
            "arrival_steps": ep.arrival_steps,
            "steps": ep.steps,
            "terminated": ep.terminated,
            "arrival_heights": ep.arrival_heights,
        }
    text = json.dumps(
        {"key": key, "rows": rows, "removed": removed, "first": first, "seconds": seconds},
        default=_plain,
    )
    atomic.write_text(d / "part.json", text)


def evaluated_part(
    out: Path,
    name: str,
    runs: dict[str, Path] | None,
    budget: Budget,
    seed: int,
    compute: Callable[[], tuple[list, list, dict[str, SimulationResult]]],
    log: Callable[[str], None] | None = None,
    times: dict[str, float | None] | None = None,
) -> tuple[list, list, dict[str, SimulationResult]]:
    """``compute()`` (rows, rows of the causal control, results), or what an earlier
    invocation kept in ``out/parts/NAME`` for the same policies, budget, seed and code.

    The results kept are each case's first episode (what the figures show); a reused part
    gives exactly the rows it gave when it was evaluated (tested). ``times[name]``: the
    seconds the part's evaluation took, whenever it was evaluated."""
    d = out / PARTS / name
    key = part_key(name, runs, budget, seed)
    kept = _load_part(d, key)
    if kept is not None:
        if log is not None:
            log(f"part {name}: evaluated before, kept in {PARTS}/{name}")
        if times is not None:
            times[name] = kept[3]
        return kept[:3]
    t0 = time.perf_counter()
    rows, removed, results = compute()
    seconds = time.perf_counter() - t0
    _save_part(d, key, rows, removed, results, seconds)
    if times is not None:
        times[name] = seconds
    return (
        json.loads(json.dumps(rows, default=_plain)),
        json.loads(json.dumps(removed, default=_plain)),
        results,
    )
