"""Training seeds, the budget study and the report's tables over them, without training:
``train_run`` is replaced by a stand-in that records each config and marks the run finished."""

import itertools
import json

import pytest

from crestrl.config import load_config
from crestrl.reproduce import planning
from crestrl.reproduce.attribution import attribute
from crestrl.reproduce.claims import Verdict
from crestrl.reproduce.report import (
    across,
    budget_study,
    claim,
    gamma_study,
    report_json,
    trend,
)
from crestrl.reproduce.report_page import report_md
from crestrl.reproduce.run import _learned_runs
from crestrl.seeding import training_seeds

YES, NO = "✓\u00a0holds", "✗\u00a0**fails**"  # the marks, with a no-break space
_META = {
    "budget": "tiny",
    "seed": 3,
    "train_seeds": [11],
    "targets": ["fig5", "budget"],
    "pretrained": None,
    "wall_minutes": 1.0,
}


def test_training_seeds_are_distinct_reproducible_and_prefix_stable():
    three = training_seeds(2024, 3)
    assert len(set(three)) == 3
    assert training_seeds(2024, 3) == three
    assert training_seeds(2024, 5)[:3] == three  # adding seeds keeps the first ones
    assert set(training_seeds(7, 3)).isdisjoint(three)


@pytest.fixture
def fake_training(monkeypatch):
    """Every trained config by run directory; each run gets final/training.json."""
    seen = {}

    def train_run(cfg, run, progress=None, evaluate=None):
        seen[run.relative_to(run.parents[1]).as_posix()] = cfg
        (run / "final").mkdir()
        (run / "final" / "training.json").write_text(
            json.dumps({"env_steps": cfg.train.total_env_steps, "episodes": 1})
        )

    monkeypatch.setattr("crestrl.training.trainer.train_run", train_run)
    return seen


def test_each_seed_trains_every_stage_from_its_own_parents(tmp_path, fake_training):
    seeds = training_seeds(1, 2)
    budget = planning.BUDGETS["tiny"]
    by_seed, by_scale, _, gammas = _learned_runs(
        ["fig5", "fig6"], tmp_path, budget, seeds, {}, None, print
    )
    assert len(by_seed) == 2 and by_scale == {} and gammas == {}
    for i, runs in enumerate(by_seed):
        for stage, run in runs.items():
            assert run == tmp_path / "runs" / f"seed{i}" / stage
            cfg = fake_training[f"seed{i}/{stage}"]
            assert cfg.seed == seeds[i]
            parent = planning.STAGES[stage].init
            expected = str((tmp_path / "runs" / f"seed{i}" / parent).resolve()) if parent else ""
            assert cfg.train.init_from == expected, stage
    # the same configs again: every stage is reused, none trained twice
    fake_training.clear()
    _learned_runs(["fig5", "fig6"], tmp_path, budget, seeds, {}, None, print)
    assert fake_training == {}


def test_budget_study_trains_the_collective_stages_longer_from_the_first_seed(
    tmp_path, fake_training
):
    seeds = training_seeds(1, 2)
    budget = planning.BUDGETS["tiny"]
    by_seed, by_scale, controls, _ = _learned_runs(
        ["budget"], tmp_path, budget, seeds, {}, None, print
    )
    assert sorted(by_scale) == list(planning.BUDGET_SCALES)
    # the control: the C3a stages again at 1x on the paper's fields, the rest the first seed's
    (control,) = controls.values()
    assert list(controls) == [planning.FIELDS_CONTROL]
    for stage, run in control.items():
        if stage in planning.C3A_STAGES:
            cfg = fake_training[f"{planning.FIELDS_CONTROL}/{stage}"]
            assert cfg.c3a.scheme == "paper" and cfg.train.paper_fields_fraction == 0
            assert cfg.seed == seeds[0] and cfg.train.total_env_steps == budget.train[stage]
        else:
            assert run == by_seed[0][stage]
    assert by_scale[1] == by_seed[0]
    for before, m in itertools.pairwise(planning.BUDGET_SCALES):
        runs = by_scale[m]
        assert set(planning.COLLECTIVE) <= set(runs)
        for stage in planning.COLLECTIVE:
            cfg = fake_training[f"budget{m}x/{stage}"]
            assert cfg.seed == seeds[0]
            # the steps from the multiple before to this one, continuing its learners
            assert cfg.train.total_env_steps == (m - before) * budget.train[stage]
            assert cfg.train.continue_from == str(by_scale[before][stage].resolve())
            parent = planning.STAGES[stage].init
            # parents outside the study are the first seed's runs, inside it the study's own
            where = f"budget{m}x" if parent in planning.COLLECTIVE else "seed0"
            assert cfg.train.init_from == str((tmp_path / "runs" / where / parent).resolve())
        assert runs["single_leader"] == by_seed[0]["single_leader"]
        assert not any(k.startswith(f"budget{m}x/single_leader") for k in fake_training)


def test_the_gamma_comparison_trains_each_seeds_32_stages_at_gamma_1(tmp_path, fake_training):
    seeds = training_seeds(1, 2)
    budget = planning.BUDGETS["tiny"]
    by_seed, _, _, gammas = _learned_runs(["budget"], tmp_path, budget, seeds, {}, None, print)
    assert list(gammas) == [planning.gamma_label(0), planning.gamma_label(1)]
    for i, (label, runs) in enumerate(gammas.items()):
        assert runs["single_leader"] == by_seed[i]["single_leader"]  # the seed's 3.1 network
        for stage in planning.GAMMA_STAGES:
            cfg = fake_training[f"{label}/{stage}"]
            base = fake_training[f"seed{i}/{stage}"]
            assert cfg.leader_agent.gamma == 1.0 and cfg.leader_agent.time_input
            assert base.leader_agent.gamma < 1.0 and not base.leader_agent.time_input
            assert cfg.seed == seeds[i] and cfg.train.init_from == base.train.init_from
            # nothing else differs from the seed's own stage
            same = cfg.replace(leader_agent=base.leader_agent)
            assert same == base, stage
    assert not any(k.startswith("gamma1-seed0/single_leader") for k in fake_training)


def _gamma_claims(stuck):
    """3.2-slower and 3.2-arrive claims with ``stuck[train]`` CoA groups never at 90 %."""
    out = []
    for train, n in stuck.items():
        numbers = {"never_reached_90pct_coa": n, "median_steps_to_90pct_coa": 300.0 + n}
        slower = Verdict("3.2-slower", n < 3, numbers, "test", f"{train}: {n}")
        out.append(claim(slower, "learned, no CoA", train=train))
        arrive = Verdict("3.2-arrive", n == 0, {}, "test", f"{train}: {n}")
        out.append(claim(arrive, "learned, no CoA", train=train))
    return out


PAIRS = {f"seed{i}": planning.gamma_label(i) for i in range(5)}


def test_the_gamma_comparison_favours_the_setting_with_fewer_groups_stuck():
    default = {f"seed{i}": n for i, n in enumerate([0, 1, 2, 0, 5])}
    worse = {planning.gamma_label(i): n for i, n in enumerate([4, 6, 3, 8, 9])}
    study = gamma_study(_gamma_claims(default | worse), PAIRS)
    assert study["favours"] == "default" and study["seeds_compared"] == 5
    assert (study["never_90_default"], study["never_90_gamma1"]) == (8, 30)
    assert study["p"] == pytest.approx(0.0625)  # all five seeds one way: the least p there is
    r0 = study["seeds"][0]
    assert (r0["never_90_default"], r0["never_90_gamma1"]) == (0, 4)
    assert r0["median_steps_to_90_gamma1"] == 304.0
    arrive = next(r for r in study["claims"] if r["claim"] == "3.2-arrive")
    assert (arrive["holds_default"], arrive["decided_default"]) == (2, 5)
    assert (arrive["holds_gamma1"], arrive["decided_gamma1"]) == (0, 5)
    # reversed: gamma 1 leaves fewer groups stuck
    better = {planning.gamma_label(i): 0 for i in range(5)}
    assert gamma_study(_gamma_claims(default | better), PAIRS)["favours"] == "gamma1"
    # absent: as many stuck in both
    same = {planning.gamma_label(i): n for i, n in enumerate(default.values())}
    tie = gamma_study(_gamma_claims(default | same), PAIRS)
    assert tie["favours"] == "neither" and tie["p"] is None


def test_the_gamma_comparison_with_too_little_data_decides_nothing():
    one = gamma_study(_gamma_claims({"seed0": 0, planning.gamma_label(0): 7}), PAIRS)
    assert one["seeds_compared"] == 1 and one["p"] is None
    # a seed without its gamma-1 runs is not compared
    none = gamma_study(_gamma_claims({"seed0": 0, "seed1": 2}), PAIRS)
    assert none["seeds_compared"] == 0 and none["favours"] is None
    assert none["never_90_default"] is None
    md = report_md(report_json([], {**_META, "gamma_study": none}))
    assert "favour **nothing (no seed measured in both settings)**" in md


def test_the_report_gives_training_and_evaluation_time_apart():
    assert "(training" not in report_md(report_json([], _META))  # a report from before
    meta = {**_META, "training_minutes": 2.0, "evaluation_minutes": 3.25}
    md = report_md(report_json([], {**meta, "parts_minutes": {"fig5-rule": 1.5, "old": None}}))
    assert (
        "1.0 min on the machine that ran it (training 2.0, evaluation 3.2; the 1 evaluated " in md
    )
    assert "took 1.5 min in all" in md
    # every stage counted once, a run reused under several keys too
    where = {
        "seed0/leaders_coa": ("runs/seed0/leaders_coa", 120.0),
        "seed0/single_leader": ("runs/seed0/single_leader", 60),
        "budget2x/single_leader": ("runs/seed0/single_leader", 60),
    }
    training = [
        {"run": k, "path": p, "wall_seconds": w, "world_steps": 1, "episodes": 1, "paper": ""}
        for k, (p, w) in where.items()
    ]
    md = report_md(report_json([], {**meta, "training": training}))
    assert "the 2 training stages took 3.0 min in all, each on one core" in md


def test_the_training_table_counts_a_continued_run_with_the_runs_before_it(tmp_path):
    from crestrl.reproduce.run import _training_table

    runs = {}
    for key, steps, cont in (
        ("seed0/leaders_coa", 360, None),
        ("budget2x/leaders_coa", 360, "seed0/leaders_coa"),
        ("budget4x/leaders_coa", 720, "budget2x/leaders_coa"),
    ):
        run = tmp_path / key
        (run / "final").mkdir(parents=True)
        sets = [f"train.continue_from={str(runs[cont])!r}"] if cont else []
        (run / "config.toml").write_text(load_config("leaders_coa", sets).to_toml())
        info = {"env_steps": steps, "episodes": 1, "wall_seconds": 1.0}
        (run / "final" / "training.json").write_text(json.dumps(info))
        runs[key] = run
    table = _training_table(runs, tmp_path, None)
    assert [(t["continues"], t["world_steps_total"]) for t in table] == [
        (None, 360),
        ("seed0/leaders_coa", 720),
        ("budget2x/leaders_coa", 1440),
    ]
    md = report_md(report_json([], {**_META, "training": table}))
    assert "| leaders_coa | 360 | 1 | 720 (+360) | 1,440 (+720) |" in md
    assert "each multiple continues the one before it" in md
    # a report of runs that continue nothing says nothing of it
    for t in table:
        t["continues"] = None
    md = report_md(report_json([], {**_META, "training": table}))
    assert "| leaders_coa | 360 | 1 | 360 | 720 |" in md
    assert "continues" not in md


def test_the_budget_table_says_how_the_multiples_were_trained():
    from crestrl.reproduce.report_page import _budget

    row = {"claim": "3.2-cluster", "policy": "learned", "holds_1x": True, "holds_2x": False}
    row |= {"moves": "yes -> no"}
    assert "trained again from the first training seed at 1x, 2x" in "\n".join(_budget([row]))
    text = "\n".join(_budget([row], continued=True))
    assert "each multiple continuing the one before" in text and "again" not in text


def test_scaled_multiplies_only_the_named_stages():
    full = planning.BUDGETS["full"]
    twice = planning.scaled(full, 2)
    for stage, steps in full.train.items():
        if stage in planning.COLLECTIVE:
            base = steps or load_config(planning.STAGES[stage].scenario).train.total_env_steps
            assert twice.train[stage] == 2 * base
        else:
            assert twice.train[stage] == steps


def _claims(holds_by_train):
    out = []
    for train, holds in holds_by_train.items():
        v = Verdict("3.2-cluster", holds, {"drop": 0.1}, "test", f"{train}: {holds}")
        out.append(claim(v, "learned", train=train))
    out.append(claim(Verdict("3.2-cluster", True, {"drop": 0.2}, "test", "rule"), "rule"))
    return out


def test_report_entries_aggregate_the_seeds_and_keep_the_rule():
    main = across(_claims({"seed0": True, "seed1": False, "budget2x": True}))
    assert [(c.policy, c.holds) for c in main] == [("learned", False), ("rule", True)]
    assert main[0].numbers["by_seed"] == [True, False]  # budget runs are not seeds
    assert across(_claims({"seed0": True, "seed1": True}))[0].holds is True


def test_budget_study_rows_and_trend():
    rows = budget_study(
        _claims({"seed0": False, "seed1": True, "budget2x": True, "budget4x": True}), (1, 2, 4)
    )
    assert len(rows) == 1
    r = rows[0]
    assert (r["holds_1x"], r["holds_2x"], r["holds_4x"]) == (False, True, True)
    assert r["moves"] == "no -> yes -> yes" and r["summary_2x"] == "budget2x: True"
    assert trend([True, True, True]) == "same" and trend([None, None]) == "same"
    assert trend([True, None]) == "yes -> n/a"


def test_report_shows_per_seed_rows_the_budget_table_and_the_paper_budget(tmp_path):
    claims = _claims({"seed0": True, "seed1": False, "budget2x": True, "budget4x": False})
    meta = {
        "budget": "tiny",
        "seed": 3,
        "train_seeds": [11, 12],
        "targets": ["fig5", "budget"],
        "pretrained": None,
        "wall_minutes": 1.0,
        "training": [
            {
                "run": "seed0/leaders_coa",
                "world_steps": 360000,
                "episodes": 812,
                "paper": planning.PAPER_EPISODES["leaders_coa"][1],
                "path": "runs/seed0/leaders_coa",
            }
        ],
    }
    md = report_md(report_json(claims, meta, budget_study(claims, (1, 2, 4))))
    # the summary: the learned claim fails (one seed fails), the rule's holds
    assert "| [3.2-cluster](#32-cluster-" in md and f"| {YES} | {NO}: 1 of 2 seeds hold |" in md
    assert "Of the 2 verdicts, **1 hold**: 1 of 1 for the agent-based model, 0 of 1" in md
    # the claim's section: each seed and each budget below its policy
    assert f"| learned | all 2 training seeds | 1 of 2 hold | {NO} |" in md
    assert f"| | seed1 | seed1: False | {NO} |" in md
    assert f"| | seed0 at 4x budget | budget4x: False | {NO} |" in md
    assert f"| 3.2-cluster | learned | {YES} | {YES} | {NO} | yes -> yes -> no |" in md
    assert "| leaders_coa | 360,000 | 812 | 100,000 episodes |" in md
    assert "1x on the paper's fields |" not in md  # no control: no column


def test_the_fields_control_is_a_column_beside_the_budgets():
    claims = _claims({"seed0": True, "budget2x": True, "budget4x": False, "paperfields": False})
    rows = budget_study(claims, (1, 2, 4), ("paperfields",))
    (r,) = rows
    assert r["moves"] == "yes -> yes -> no"  # the trend is over the budgets only
    assert r["control_paperfields"] is False and r["control_summary_paperfields"]
    meta = _META
    shown = [c for c in claims if c.train in ("seed0", "")]
    md = report_md(report_json(shown, meta, rows))
    header = "| claim | policy | 1x | 2x | 4x | training more | 1x on the paper's fields |"
    assert header in md
    assert f"| 3.2-cluster | learned | {YES} | {YES} | {NO} | yes -> yes -> no | {NO} |" in md
    assert f"| | seed0, 1x on the paper's fields | paperfields: False | {NO} |" in md


class _InProcess:
    """An executor that runs each job in this process once the jobs it waits for are done,
    recording the order (so the stand-in trainer above sees every stage)."""

    name = "in-process"

    def __init__(self):
        self.order = []

    def run(self, jobs, on_done=None, storage=None):
        from crestrl.experiments.executors import JobResult

        done, todo = {}, list(jobs)
        while todo:
            job = next(j for j in todo if all(d in done for d in j.after))
            todo.remove(job)
            self.order.append((job.key, job.after))
            done[job.key] = JobResult(job.key, job.fn(*job.args, **job.kwargs), self.name, "", 0)
            if on_done is not None:
                on_done(done[job.key])
        return done


def test_an_executor_gets_every_stage_after_the_one_it_starts_from(tmp_path, fake_training):
    seeds = training_seeds(1, 2)
    budget = planning.BUDGETS["tiny"]
    ex = _InProcess()
    targets = ["fig5", "fig6", "budget"]
    by_seed, _, _, _ = _learned_runs(targets, tmp_path, budget, seeds, {}, None, print, ex)
    trained = dict(fake_training)
    after = dict(ex.order)
    assert set(after) == set(trained)  # every stage is one job, none trained outside it
    for key, cfg in trained.items():
        stage = key.split("/")[1]
        parent = planning.STAGES[stage].init
        if parent is None:
            assert after[key] == (), key
            continue
        # the job waits for the planned stage whose run it starts from, in its own prefix or
        # (budget study, stages outside it) the first seed's
        wait, *goes_on = after[key]
        assert cfg.train.init_from == str((tmp_path / "runs" / wait).resolve()), key
        assert wait.endswith(f"/{parent}")
        # and a budget multiple after the one before it, whose learners it continues
        before = {"budget2x": "seed0", "budget4x": "budget2x", "budget8x": "budget4x"}
        prefix = key.split("/")[0]
        if prefix in before or prefix == "budget16x":
            assert goes_on == [f"{before.get(prefix, 'budget8x')}/{stage}"], key
            assert cfg.train.continue_from == str((tmp_path / "runs" / goes_on[0]).resolve())
        else:
            assert goes_on == [] and cfg.train.continue_from == "", key
    # the same runs and configs as training one stage after another in this process
    fake_training.clear()
    again = tmp_path / "sequential"
    seq_seed, _, _, _ = _learned_runs(targets, again, budget, seeds, {}, None, print)
    assert {k: c.to_toml().replace(str(again), "") for k, c in fake_training.items()} == {
        k: c.to_toml().replace(str(tmp_path), "") for k, c in trained.items()
    }
    assert [sorted(r) for r in seq_seed] == [sorted(r) for r in by_seed]


@pytest.mark.slow
def test_stages_trained_on_a_process_pool_equal_those_trained_in_turn(tmp_path):
    import hashlib

    from crestrl.experiments.executors import LocalExecutor

    budget = planning.BUDGETS["tiny"]
    names = planning.stages_for(["fig5"])[:2]  # single_leader, then leaders_cil from it
    prints = []
    for where, executor in (("pool", LocalExecutor(jobs=2)), ("turn", None)):
        todo = []
        for i, seed in enumerate(training_seeds(3, 2)):
            _, planned = planning.plan_stages(
                names, tmp_path / where, budget, seed, {}, print, f"seed{i}", planned=todo
            )
            todo += planned
        planning.run_planned(todo, tmp_path / where, print, executor)
        prints.append(
            {
                p.relative_to(tmp_path / where).as_posix(): hashlib.sha256(p.read_bytes()).digest()
                for p in sorted((tmp_path / where / "runs").glob("*/*/final/*.pt"))
            }
        )
    assert len(prints[0]) == 4 and prints[0] == prints[1]


_STAGE_SCRIPT = """
import sys
from pathlib import Path
from crestrl.config import load_config
from crestrl.reproduce.planning import train_stage
cfg = load_config(Path(sys.argv[1]))
train_stage(cfg, Path(sys.argv[2]), "seed0/single_leader", progress=False)
"""


@pytest.mark.slow
def test_a_stage_killed_after_a_checkpoint_continues_exactly(tmp_path, monkeypatch):
    """reproduce continues a stage killed after a checkpoint, as `crestrl train --resume`
    does: the same networks and logs as a stage that was never stopped."""
    import csv
    import hashlib
    import os
    import signal
    import subprocess
    import sys
    import time
    import types

    from tiny_training import TINY_LEARNER

    from crestrl.config import load_config
    from crestrl.reproduce.planning import resumable, train_stage

    sets = [*TINY_LEARNER, "train.total_env_steps=40000", "train.checkpoint_every=20"]
    sets += ["train.eval_every=0", "seed=3"]
    cfg = load_config("single_leader", sets)
    whole, killed = tmp_path / "whole", tmp_path / "killed"
    train_stage(cfg, whole, "seed0/single_leader", progress=False)
    toml = tmp_path / "config.toml"
    toml.write_text(cfg.to_toml())
    proc = subprocess.Popen([sys.executable, "-c", _STAGE_SCRIPT, str(toml), str(killed)])
    deadline = time.monotonic() + 300
    while not (killed / "checkpoint" / "manifest.json").is_file():
        assert proc.poll() is None and time.monotonic() < deadline
        time.sleep(0.05)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    assert not (killed / "final").exists()
    assert resumable(killed, cfg)

    def replaced(path, *args, **kwargs):
        raise AssertionError(f"{path} was trained again from the start")

    with monkeypatch.context() as m:  # the stage continues: nothing is removed
        m.setattr(planning, "shutil", types.SimpleNamespace(rmtree=replaced))
        train_stage(cfg, killed, "seed0/single_leader", progress=False)

    def digest(run):
        out = [hashlib.sha256(p.read_bytes()).hexdigest() for p in sorted(run.glob("final/*.pt"))]
        wall = ("wall_seconds", "charts/steps_per_second")
        for name in ("progress.csv", "episodes.csv"):
            rows = list(csv.DictReader((run / name).open(newline="")))
            out.append([{k: v for k, v in r.items() if k not in wall} for r in rows])
        return out

    assert digest(killed) == digest(whole)
    assert not resumable(killed, cfg)  # finished


def test_the_budget_figure_follows_each_measure_over_budgets_and_seeds(tmp_path):
    """Each measure's line goes through the first seed at 1x and the budget runs; every seed's
    1x value is a cross; a multiple a claim lacks is a gap (NaN), not an error."""
    import math

    from crestrl.reproduce.figures import budget_figure, budget_series

    numbers = {"seed0": 27, "seed1": 30, "seed2": 14, "budget2x": 6, "budget4x": 4}
    numbers["paperfields"] = 9
    claims = []
    for train, never in numbers.items():
        v = Verdict("3.2-slower", False, {"never_reached_90pct_coa": never}, "t", "s")
        claims.append(claim(v, "learned, fine-tuned", train=train))
        v = Verdict("3.3-lead", False, {"arrived_fraction_with_without": (0.1, 0.0)}, "t", "s")
        claims.append(claim(v, "learned, paper", train=train))
    claims.append(
        claim(Verdict("3.2-slower", True, {"never_reached_90pct_coa": 0}, "t", "s"), "rule")
    )
    data = budget_series(claims, (1, 2, 4, 8), ("paperfields",))
    line, seeds, ctrl = data[("3.2-slower", "never_reached_90pct_coa")]["learned, fine-tuned"]
    assert line[:3] == [27.0, 6.0, 4.0] and math.isnan(line[3])
    assert seeds == [27.0, 30.0, 14.0] and ctrl == [9.0]
    assert list(data[("3.2-slower", "never_reached_90pct_coa")]) == ["learned, fine-tuned"]
    assert data[("3.3-lead", "arrived_fraction_with_without")]["learned, paper"][0][0] == 0.1
    assert data[("3.2-cluster", "relative_drop")] == {}  # not measured: an empty panel
    path = tmp_path / "budget.png"
    budget_figure(claims, (1, 2, 4, 8), path, ("paperfields",))
    assert path.stat().st_size > 1000


def _report(learned_by_seed, rule=True, study=None, gamma=None, cid="3.3-lead"):
    """A report.json of one learned claim (per seed) beside the agent-based model's."""
    policy = "learned, paper's follower rule"
    by_seed = [
        {"train": f"seed{i}", "id": cid, "policy": policy, "holds": h}
        for i, h in enumerate(learned_by_seed)
    ]
    holds = all(learned_by_seed) if None not in learned_by_seed else None
    claims = [
        {"train": "", "id": cid, "policy": policy, "holds": holds},
        {"train": "", "id": cid, "policy": "rule, paper's follower rule", "holds": rule},
    ]
    rows = [] if study is None else [{"claim": cid, "policy": policy, **study}]
    return {
        "claims": claims,
        "claims_by_seed": by_seed,
        "budget_study": rows,
        "gamma_study": None
        if gamma is None
        else {"claims": [{"claim": cid, "policy": policy, **gamma}]},
    }


def test_a_failing_learned_claim_is_attributed_to_what_the_numbers_show():
    fails = [False] * 5
    at = {"holds_1x": False, "holds_2x": False, "holds_16x": False}
    # the agent-based model fails it too
    (a,) = attribute(_report(fails, rule=False, study=at))
    assert a["causes"] == ["model"] and (a["seeds_holding"], a["seeds"]) == (0, 5)
    # the largest budget holds it; the fields control holds it; gamma 1 holds it for more seeds
    assert attribute(_report(fails, study={**at, "holds_16x": True}))[0]["causes"] == ["budget"]
    both = {**at, "holds_16x": True, "control_paperfields": True}
    assert attribute(_report(fails, study=both))[0]["causes"] == ["budget", "fields"]
    gamma = {"holds_default": 0, "holds_gamma1": 2}
    assert attribute(_report(fails, study=at, gamma=gamma))[0]["causes"] == ["gamma"]
    # none of them: the seeds' spread when some hold, else what the agents learn
    some = [True, True, False, True, True]
    assert attribute(_report(some, study=at))[0]["causes"] == ["seeds"]
    worse = {"holds_default": 2, "holds_gamma1": 0}
    (a,) = attribute(_report(fails, study={**at, "control_paperfields": False}, gamma=worse))
    assert a["causes"] == ["learning"]
    assert a["tried"] == ["16x the training budget", "training on the paper's fields", "gamma = 1"]
    from crestrl.reproduce.report_page import _attribution

    md = "\n".join(_attribution(_report(fails, study=at)))
    assert "what the agents learn: it fails with 16x the training budget too |" in md
    # a claim that holds, or is not decided, is not attributed
    assert attribute(_report([True] * 5, study=at)) == []
    assert attribute(_report([None] * 5, study=at)) == []


def test_too_little_to_attribute_is_said_so():
    (a,) = attribute(_report([False], study=None))
    assert a["causes"] == ["unmeasured"]
    from crestrl.reproduce.report_page import _attribution

    md = "\n".join(_attribution(_report([False])))
    assert "## What the failing learned claims come down to" in md
    assert "| 3.3-lead | learned, paper's follower rule | 0 of 1 | not measured" in md


def test_a_pretrained_set_gives_the_gamma_runs_it_holds(tmp_path, fake_training):
    from crestrl.reproduce.pretrained import PretrainedSet

    names = [*planning.STAGES]
    runs = {f"seed{i}/{n}": tmp_path / f"seed{i}" / n for i in (0, 1) for n in names}
    for m in planning.BUDGET_SCALES[1:]:
        runs |= {f"budget{m}x/{n}": tmp_path / f"budget{m}x" / n for n in names}
    gamma = {
        f"gamma1-seed0/{n}": tmp_path / "g0" / n for n in ("single_leader", *planning.GAMMA_STAGES)
    }
    budget = planning.BUDGETS["tiny"]

    def learned(held):
        pset = PretrainedSet(tmp_path, "set", "tiny", 1, (11, 12), held)
        return _learned_runs(["budget"], tmp_path / "out", budget, [11, 12], {}, pset, print)

    # a set exported before the gamma comparison: none, and no control either
    _, _, controls, gammas = learned(runs)
    assert gammas == {} and controls == {}
    # the first seed's gamma runs only: that seed is compared, from the set's directories
    *_, gammas = learned(runs | gamma)
    assert list(gammas) == ["gamma1-seed0"]
    assert gammas["gamma1-seed0"]["leaders_coa"] == tmp_path / "g0" / "leaders_coa"
    assert fake_training == {}  # nothing trained
