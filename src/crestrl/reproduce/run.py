"""``crestrl reproduce``: train what the targets need, run every case, decide every claim.

Each target writes ``DIR/<target>/`` with its PNG figures and the per-episode rows behind them
(CSV; a ``train`` column names the training seed or budget multiple of learned rows);
``DIR/report.md`` and ``DIR/report.json`` put every claim beside our numbers, for the learned
policies (each training seed, and over all of them) and for the agent-based model on the same
starts, the budget study (target ``budget``) and the training budgets beside the paper's.
The 3.2 and 3.3 episodes of each set of runs are kept in ``DIR/parts`` as they finish
(:func:`crestrl.reproduce.parts.evaluated_part`); a later invocation into the same ``DIR``
reuses the parts evaluated with the same policies, budget, seed and code.
"""

from __future__ import annotations

import dataclasses
import itertools
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from tqdm import tqdm

from crestrl.config import Config, load_config
from crestrl.errors import ConfigError, CrestrlError
from crestrl.experiments.simulate import SimulationResult
from crestrl.io import atomic
from crestrl.io.paths import refuse_links
from crestrl.io.rundir import check_can_write, mark_output
from crestrl.reproduce import claims as cl
from crestrl.reproduce.cases import (
    CONTACT_FACTOR,
    arrival_rows,
    direction_rows,
)
from crestrl.reproduce.figures import budget_figure, figure_5, figure_6
from crestrl.reproduce.parts import RULES, evaluated_part, rows_32, rows_33
from crestrl.reproduce.planning import (
    BUDGET_SCALES,
    BUDGETS,
    C3A_STAGES,
    COLLECTIVE,
    FIELDS_CONTROL,
    GAMMA_STAGES,
    PAPER_EPISODES,
    TARGETS,
    Budget,
    PlannedStage,
    continued,
    gamma_label,
    paper_fields,
    paper_gamma,
    plan_stages,
    portable,
    relative,
    run_key,
    run_planned,
    stages_for,
)
from crestrl.reproduce.pretrained import PACKAGE_SET, PretrainedSet, training_info
from crestrl.reproduce.report import (
    Claim,
    append_source_check,
    budget_study,
    claim,
    gamma_study,
    report_json,
    write_rows,
)
from crestrl.reproduce.report_page import report_md
from crestrl.reproduce.videos import videos
from crestrl.seeding import training_seeds

__all__ = [
    "claims_32",
    "claims_33",
    "fig4_and_s1",
    "fig5",
    "fig6",
    "reproduce",
    "verdicts_32",
    "verdicts_33",
]


# ---- 3.1


def fig4_and_s1(
    run: Path, out: Path, budget: Budget, seed: int, targets: Sequence[str], train: str = "seed0"
) -> list[Claim]:
    """Fig. 4 and S1 of one 3.1 run; its tables go to ``out/fig4`` and ``out/figS1`` for the
    first seed, to ``out/fig4/TRAIN`` and ``out/figS1/TRAIN`` for the others."""
    from crestrl.experiments.evaluate import (
        DIRECTION_ARRAYS,
        arrival_comparison,
        direction_errors,
        write_evaluation_figures,
        write_evaluation_tables,
    )
    from crestrl.training.actors import load_agents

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
    sub = "" if train == "seed0" else train
    for t in ("fig4", "figS1"):
        if t in targets:
            (out / t / sub).mkdir(parents=True, exist_ok=True)
    if "fig4" in targets:
        d = out / "fig4" / sub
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
        claims.append(claim(cl.directions(direction_rows(result)), "learned", extra, train))
    if "figS1" in targets:
        d = out / "figS1" / sub
        write_evaluation_tables(summary, d)
        atomic.write_json(
            d / "arrivals.json",
            {k: v for k, v in summary.items() if "arrival_steps" not in k or "mean" in k},
        )
        write_evaluation_figures(summary, d, which=("figS1",))
        starts = arrival_rows(summary)
        claims.append(claim(cl.arrival_paper(starts), "learned vs rule", train=train))
        claims.append(claim(cl.arrival_equivalent(starts), "learned vs rule", train=train))
    return claims


# ---- 3.2

#: The two no-CoA cases of 3.2 beside the CoA one: the paper's (the 3.1 network unchanged,
#: ten leaders) and ours (the 3.1 network fine-tuned on ten leaders without CoA).
CIL_VARIANTS = {
    "cil_31": "no CoA: the 3.1 network unchanged (paper)",
    "cil": "no CoA: fine-tuned on ten leaders",
}


def claims_32(rows: list[dict[str, Any]], budget: Budget) -> list[Claim]:
    """The 3.2 claims of every policy, training run set and no-CoA variant in ``rows``."""
    claims: list[Claim] = []
    for pol, train in dict.fromkeys((r["policy"], r["train"]) for r in rows):
        sel = [r for r in rows if r["policy"] == pol and r["train"] == train]
        coa = [r for r in sel if r["case"] == "coa"]
        for variant, label in CIL_VARIANTS.items():
            cil = [r for r in sel if r["case"] == variant]
            if not cil:
                continue
            who = pol if pol == "rule" else f"{pol}, {label}"
            for v in verdicts_32(cil, coa, budget.max_steps_32):
                claims.append(claim(v, who, train=train))
    return claims


def verdicts_32(
    cil: Sequence[dict[str, Any]], coa: Sequence[dict[str, Any]], max_steps: int
) -> list[cl.Verdict]:
    """Every claim of 3.2 on the rows of one no-CoA case and the CoA case, episodes of at most
    ``max_steps`` steps."""
    return [
        cl.slower_with_coa(cil, coa, max_steps),
        cl.cluster_with_coa(cil, coa),
        cl.arrive_32(cil, coa),
    ]


def fig5(
    rule_rows: list[dict[str, Any]],
    learned_rows: list[dict[str, Any]],
    results: dict[str, SimulationResult],
    configs: dict[str, Config],
    out: Path,
) -> None:
    """Fig. 5 (the agent-based model and the first seed) and every row behind it."""
    d = out / "fig5"
    d.mkdir(parents=True, exist_ok=True)
    write_rows(d / "episodes.csv", [*learned_rows, *rule_rows])
    first = [r for r in learned_rows if r["train"] == "seed0"]
    figure_5(results, [*first, *rule_rows], configs, d)


# ---- 3.3


def claims_33(
    rows: list[dict[str, Any]], removed: list[dict[str, Any]], budget: Budget
) -> list[Claim]:
    """The 3.3 claims of every policy, training run set and follower rule in ``rows``."""
    claims: list[Claim] = []
    for pol, train in dict.fromkeys((r["policy"], r["train"]) for r in rows):
        for rule in RULES:
            sel = [r for r in rows if (r["policy"], r["train"], r["rule"]) == (pol, train, rule)]
            if not sel:
                continue
            without = [
                r for r in removed if (r["policy"], r["train"], r["rule"]) == (pol, train, rule)
            ]
            label = (
                "paper's follower rule"
                if rule == "paper"
                else "followers sense leader C3a (option)"
            )
            who = f"{pol}, {label}"
            for v in verdicts_33(sel, without, budget.max_steps_33):
                claims.append(claim(v, who, train=train))
    return claims


def verdicts_33(
    with_leaders: Sequence[dict[str, Any]],
    without_leaders: Sequence[dict[str, Any]],
    max_steps: int,
) -> list[cl.Verdict]:
    """Every claim of 3.3 on the rows of the starts with their leaders and of the same starts
    with the leaders removed, episodes of at most ``max_steps`` steps."""
    return [
        cl.leaders_guide(with_leaders, without_leaders),
        cl.group_early(with_leaders, CONTACT_FACTOR),
        cl.leaders_arrive(with_leaders, max_steps),
        cl.all_arrive(with_leaders, max_steps),
    ]


def fig6(
    rows: list[dict[str, Any]],
    removed: list[dict[str, Any]],
    results: dict[str, SimulationResult],
    configs: dict[str, Config],
    out: Path,
) -> None:
    """Fig. 6 (the agent-based model and the first seed) and every row behind it."""
    d = out / "fig6"
    d.mkdir(parents=True, exist_ok=True)
    write_rows(d / "episodes.csv", rows)
    write_rows(d / "leaders_removed.csv", removed)
    first = [r for r in rows if r["train"] in ("", "seed0")]
    figure_6(results, first, configs, d)


# ---- the command


def _learned_runs(
    targets: Sequence[str],
    out: Path,
    budget: Budget,
    seeds: list[int],
    given: dict[str, Path],
    pretrained: PretrainedSet | None,
    log: Callable[[str], None],
    executor: Any = None,
) -> tuple[
    list[dict[str, Path]],
    dict[int, dict[str, Path]],
    dict[str, dict[str, Path]],
    dict[str, dict[str, Path]],
]:
    """The runs of every training seed, of every budget multiple of the budget study (1x: the
    first seed's), of its control (:data:`FIELDS_CONTROL`: the first seed's C3a stages on
    the paper's fields) and of the gamma comparison (:func:`gamma_label` of each seed: its
    3.2 stages at gamma 1). Looked up in ``pretrained`` (the controls only where the set
    holds them), or planned together and trained, in this process or on ``executor`` (every
    stage after the one it starts from)."""
    todo: list[PlannedStage] = []

    def get(
        names: Sequence[str],
        prefix: str,
        b: Budget,
        s: int,
        g: dict[str, Path],
        continues: dict[str, Path] | None = None,
    ) -> dict[str, Path]:
        if pretrained is not None:
            return pretrained.runs_for(prefix, names)
        runs, planned = plan_stages(
            names, out, b, s, g, log, prefix, planned=todo, continues=continues
        )
        todo.extend(planned)
        return runs

    needed = stages_for(targets, given)
    by_seed = [
        get(needed, f"seed{i}", budget, s, given if i == 0 else {}) for i, s in enumerate(seeds)
    ]
    by_scale: dict[int, dict[str, Path]] = {}
    controls: dict[str, dict[str, Path]] = {}
    if "budget" in targets:
        by_scale[1] = by_seed[0]
        first = {n: r for n, r in by_seed[0].items() if n not in COLLECTIVE}
        names = stages_for(["budget"], first)
        scales = budget_scales(pretrained)
        for before, m in itertools.pairwise(scales):
            # each multiple trains on from the one before: its collective stages continue
            goes_on = {n: r for n, r in by_scale[before].items() if n in COLLECTIVE}
            b = continued(budget, m, before)
            by_scale[m] = get(names, f"budget{m}x", b, seeds[0], first, goes_on)
        held = pretrained is None or f"{FIELDS_CONTROL}/leaders_coa" in pretrained.runs
        if held:
            # the other stages, and the parents outside the control, are the first seed's
            given = {n: r for n, r in by_seed[0].items() if n not in C3A_STAGES}
            names = stages_for(["budget"], given)
            controls[FIELDS_CONTROL] = get(
                names, FIELDS_CONTROL, paper_fields(budget), seeds[0], given
            )
    gammas: dict[str, dict[str, Path]] = {}
    if "budget" in targets:
        for i, s in enumerate(seeds):
            label = gamma_label(i)
            if pretrained is not None and f"{label}/leaders_coa" not in pretrained.runs:
                continue
            # every stage but the 3.2 ones is the seed's own
            given = {n: r for n, r in by_seed[i].items() if n not in GAMMA_STAGES}
            # the 3.1 network too: the set names the run each 3.2 stage started from
            names = ["single_leader", *stages_for(["fig5"], given)]
            gammas[label] = get(names, label, paper_gamma(budget), s, given)
    run_planned(todo, out, log, executor)
    return by_seed, by_scale, controls, gammas


def budget_scales(pretrained: PretrainedSet | None) -> tuple[int, ...]:
    """The budget study's multiples: :data:`BUDGET_SCALES` when training, those a
    pretrained set holds when evaluating one (a set exported before 8x and 16x has 1, 2, 4)."""
    return BUDGET_SCALES if pretrained is None else pretrained.budget_scales


def _training_table(runs: dict[str, Path], out: Path, pretrained: PretrainedSet | None) -> list:
    """World steps and episodes each run trained, from its ``training.json``, beside the
    paper's budget of the stage; a run that continued another (the budget study's
    multiples) also names it and counts the steps of the whole chain."""
    by_path = {r.resolve(): k for k, r in runs.items()}

    def continued(key: str) -> str | None:
        cfg = runs[key] / "config.toml"
        cont = load_config(cfg).train.continue_from if cfg.is_file() else ""
        if not cont:
            return None
        # a trained run names a path, an exported one the key (export_set)
        return cont if cont in runs else by_path.get(Path(cont).resolve())

    def total(key: str) -> int | None:
        own, before = training_info(runs[key]).get("env_steps"), continued(key)
        if own is None or before is None:
            return own
        more = total(before)
        return None if more is None else int(own) + more

    table = []
    for key, run in runs.items():
        stage = key.split("/", 1)[1]
        info = training_info(run)
        table.append(
            {
                "run": key,
                "stage": stage,
                "path": pretrained.name_of(run) if pretrained else relative(run, out),
                "world_steps": info.get("env_steps"),
                "continues": continued(key),
                "world_steps_total": total(key),
                "episodes": info.get("episodes"),
                "wall_seconds": info.get("wall_seconds"),
                "paper_episodes": PAPER_EPISODES[stage][0],
                "paper": PAPER_EPISODES[stage][1],
            }
        )
    return table


def reproduce(
    targets: Sequence[str],
    out: Path,
    *,
    budget: str = "full",
    runs: dict[str, Path] | None = None,
    seed: int = 2024,
    force: bool = False,
    learned: bool = True,
    train_seeds: int | None = None,
    pretrained: PretrainedSet | None = None,
    executor: Any = None,
    numerics_portable: bool = False,
) -> dict[str, Any]:
    """Run ``targets`` into ``out`` and write ``report.md`` / ``report.json``; see the module.

    ``train_seeds``: how many independent seeds train each learned stage (default: the
    budget's). ``pretrained``: a checked set of exported actors
    (:func:`crestrl.reproduce.pretrained.load_set`) to evaluate instead of training; its
    training seeds and budget study runs are the set's. ``executor``: train the stages on it
    (:func:`crestrl.experiments.executors.make_executor`), independent ones at once; None:
    one after another in this process, with progress bars. ``numerics_portable``: train every
    stage with ``numerics.portable = true`` and evaluate in this process, which must run in
    that mode (:mod:`crestrl.numerics`; ``crestrl reproduce --portable`` restarts itself so).
    """
    from crestrl import numerics

    targets = list(TARGETS) if "all" in targets else [t for t in TARGETS if t in targets]
    if not targets:
        raise ConfigError(f"choose targets from {', '.join((*TARGETS, 'all'))}")
    if budget not in BUDGETS:
        raise ConfigError(f"budget {budget!r}: choose one of {', '.join(BUDGETS)}")
    if train_seeds is not None and train_seeds < 1:
        raise ConfigError(f"--train-seeds {train_seeds}: must be at least 1")
    if pretrained is not None and runs:
        raise ConfigError("--pretrained evaluates the shipped agents; it takes no --runs")
    pset = pretrained if learned else None
    if pset is not None:
        if train_seeds is not None and train_seeds != len(pset.train_seeds):
            raise ConfigError(
                f"--train-seeds {train_seeds}: the pretrained set holds "
                f"{len(pset.train_seeds)} training seed(s)"
            )
        seeds = list(pset.train_seeds)
    else:
        seeds = training_seeds(seed, train_seeds or BUDGETS[budget].train_seeds)
    numerics.check(numerics_portable, f"reproduce into {out}")
    check_can_write(out, force=force, hold=True)  # out stays locked until the process exits
    if out.is_dir():  # an earlier output, written into again: no link may lead elsewhere
        refuse_links(out, f"cannot write into {out}")
    out.mkdir(parents=True, exist_ok=True)
    mark_output(out)
    b = portable(BUDGETS[budget]) if numerics_portable else BUDGETS[budget]
    t0 = time.perf_counter()
    notes: list[str] = []

    def log(msg: str) -> None:
        notes.append(msg)
        tqdm.write(msg)

    if pset is not None:
        # The shipped set by its place in the package, another by its path from out.
        label = pset.label if pset.root.resolve() == PACKAGE_SET else relative(pset.root, out)
        pset = dataclasses.replace(pset, label=label)
        log(f"pretrained agents: {pset.label} (trained at budget {pset.budget!r}); no training")
    by_seed: list[dict[str, Path]] = []
    by_scale: dict[int, dict[str, Path]] = {}
    controls: dict[str, dict[str, Path]] = {}
    gammas: dict[str, dict[str, Path]] = {}
    if learned:
        by_seed, by_scale, controls, gammas = _learned_runs(
            targets, out, b, seeds, dict(runs or {}), pset, log, executor
        )
    t_trained = time.perf_counter()
    all_runs = {
        run_key(f"seed{i}", n): r
        for i, stage_runs in enumerate(by_seed)
        for n, r in stage_runs.items()
    }
    for m, stage_runs in by_scale.items():
        if m != 1:
            all_runs.update({run_key(f"budget{m}x", n): r for n, r in stage_runs.items()})
    for label, stage_runs in (controls | gammas).items():
        all_runs.update({run_key(label, n): r for n, r in stage_runs.items()})
    # the budget study's runs beside the first seed's: each multiple, then the control
    study_runs = {f"budget{m}x": r for m, r in by_scale.items() if m != 1} | controls
    claims: list[Claim] = []
    figures: list[Path] = []
    if "fig4" in targets or "figS1" in targets:
        if not by_seed:
            raise CrestrlError("fig4 and figS1 evaluate a trained single_leader run")
        for i, stage_runs in enumerate(by_seed):
            claims += fig4_and_s1(stage_runs["single_leader"], out, b, seed, targets, f"seed{i}")
    study: list[Claim] = []
    gamma_claims: list[Claim] = []
    gamma: dict[str, Any] | None = None
    part_seconds: dict[str, float | None] = {}

    # The budget study alone needs the first seed's runs, and no agent-based rows.
    # The gamma comparison pairs every seed's 3.2 runs with its own at gamma 1.
    def evaluated(target: str) -> list[dict[str, Path]]:
        return by_seed if target in targets or (target == "fig5" and gammas) else by_seed[:1]

    def part_32(
        runs: dict[str, Path] | None, train: str, with_31: bool = True
    ) -> tuple[list[dict[str, Any]], dict[str, SimulationResult]]:
        def compute() -> tuple[list, list, dict[str, SimulationResult]]:
            rows, res, _ = rows_32(runs, train, b, seed, with_31=with_31)
            return rows, [], res

        name = f"fig5-{train or 'rule'}"
        rows, _, res = evaluated_part(out, name, runs, b, seed, compute, log, part_seconds)
        return rows, res

    def part_33(
        runs: dict[str, Path] | None, train: str
    ) -> tuple[list[dict[str, Any]], list[dict[str, Any]], dict[str, SimulationResult]]:
        def compute() -> tuple[list, list, dict[str, SimulationResult]]:
            rows, removed, res, _ = rows_33(runs, train, b, seed)
            return rows, removed, res

        name = f"fig6-{train or 'rule'}"
        return evaluated_part(out, name, runs, b, seed, compute, log, part_seconds)

    if "fig5" in targets or "budget" in targets:
        rule_rows, results = part_32(None, "") if "fig5" in targets else ([], {})
        learned_rows: list[dict[str, Any]] = []
        for i, stage_runs in enumerate(evaluated("fig5")):
            rows, res = part_32(stage_runs, f"seed{i}")
            learned_rows += rows
            if i == 0:
                results.update(res)
        for label, stage_runs in study_runs.items():
            rows = part_32(stage_runs, label, with_31=False)[0]
            # the paper's no-CoA case uses the 3.1 network, which the study does not train
            same = [
                {**r, "train": label}
                for r in learned_rows
                if r["case"] == "cil_31" and r["train"] == "seed0"
            ]
            learned_rows += rows + same
        for i, label in ((i, gamma_label(i)) for i in range(len(by_seed))):
            if label not in gammas:
                continue
            rows = part_32(gammas[label], label, with_31=False)[0]
            # the 3.1 network is the seed's, unchanged: its no-CoA rows are the seed's
            same = [
                {**r, "train": label}
                for r in learned_rows
                if r["case"] == "cil_31" and r["train"] == f"seed{i}"
            ]
            learned_rows += rows + same
        if "fig5" in targets:
            fig5(rule_rows, learned_rows, results, {}, out)
        found = claims_32([*learned_rows, *rule_rows], b)
        gamma_claims = [c for c in found if c.train in gammas]
        found = [c for c in found if c.train not in gammas]
        if gammas:
            pairs = {f"seed{i}": gamma_label(i) for i in range(len(by_seed))}
            gamma = gamma_study(
                gamma_claims + found, {k: v for k, v in pairs.items() if v in gammas}
            )
        if "fig5" in targets:
            shown = [c for c in found if c.train not in study_runs]
            claims += shown
            atomic.write_json(out / "fig5" / "claims.json", [c.as_json() for c in shown])
        study += found
    if "fig6" in targets or "budget" in targets:
        if "fig6" in targets:
            rows, removed, results = part_33(None, "")
        else:
            rows, removed, results = [], [], {}
        for i, stage_runs in enumerate(evaluated("fig6")):
            r, rm, res = part_33(stage_runs, f"seed{i}")
            rows, removed = rows + r, removed + rm
            if i == 0:
                results.update(res)
        for label, stage_runs in study_runs.items():
            r, rm, _ = part_33(stage_runs, label)
            rows, removed = rows + r, removed + rm
        if "fig6" in targets:
            fig6(rows, removed, results, {}, out)
        found = claims_33(rows, removed, b)
        if "fig6" in targets:
            shown = [c for c in found if c.train not in study_runs]
            claims += shown
            atomic.write_json(out / "fig6" / "claims.json", [c.as_json() for c in shown])
        study += found
    if "videos" in targets:
        figures += videos(by_seed[0] if learned else None, out, b, seed)
    if "budget" in targets and learned:
        (out / "budget").mkdir(exist_ok=True)
        figure = out / "budget" / "budget_measures.png"
        budget_figure(study, budget_scales(pset), figure, tuple(controls))
    pngs = sorted(p for t in targets for p in (out / t).glob("*.png"))
    figures = pngs + figures
    scales = budget_scales(pset)
    budget_rows = (
        budget_study(study, scales, tuple(controls)) if "budget" in targets and learned else []
    )
    if budget_rows:
        (out / "budget").mkdir(exist_ok=True)
        write_rows(out / "budget" / "claims.csv", budget_rows)
    if gamma is not None:
        (out / "budget").mkdir(exist_ok=True)
        write_rows(out / "budget" / "gamma_seeds.csv", gamma["seeds"])
        write_rows(out / "budget" / "gamma_claims.csv", gamma["claims"])
    meta = {
        "budget": b.name,
        "seed": seed,
        "train_seeds": seeds,
        "targets": targets,
        "pretrained": None if pset is None else {"set": pset.label, "budget": pset.budget},
        "numerics": numerics.describe(),
        "runs": {
            k: pset.name_of(v) if pset is not None else relative(v, out)
            for k, v in all_runs.items()
        },
        "training": _training_table(all_runs, out, pset),
        "wall_minutes": (time.perf_counter() - t0) / 60,
        "training_minutes": (t_trained - t0) / 60,
        "evaluation_minutes": (time.perf_counter() - t_trained) / 60,
        "parts_minutes": {k: None if v is None else v / 60 for k, v in part_seconds.items()},
        "gamma_study": gamma,
        "gamma_claims": [c.as_json() for c in gamma_claims],
        "log": notes,
    }
    report = report_json(claims, meta, budget_rows, [str(p.relative_to(out)) for p in figures])
    atomic.write_json(out / "report.json", report)
    atomic.write_text(out / "report.md", report_md(report))
    if pset is not None and pset.source is not None:
        check = append_source_check(out, pset.source)
        report["source_check"] = check
        log(
            f"verdicts against the report the set came from: {check['same_verdict']} of "
            f"{check['compared']} the same, {check['same_numbers']} with the same numbers"
        )
    return report
