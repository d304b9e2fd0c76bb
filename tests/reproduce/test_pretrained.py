"""Exported actors and pretrained sets: a round trip acts bit-identically, damage is refused
by name in one line, nothing shipped is said in one line, and ``reproduce --pretrained``
evaluates a set without training."""

import dataclasses
import json

import numpy as np
import pytest
import torch

from crestrl import cli
from crestrl.agents.ddpg import DDPG
from crestrl.envs import task
from crestrl.errors import CrestrlError
from crestrl.io.manifest import ManifestError
from crestrl.reproduce import planning, pretrained
from crestrl.reproduce import report as report_mod
from crestrl.training.actors import export_actors, is_actor_dir, load_actors, load_agents
from crestrl.training.learners import agent_config


def fake_run(run, stage, seed):
    """A finished run of ``stage`` whose networks are random and whose target actor differs
    from its online actor (as after training)."""
    cfg = planning.stage_config(stage, planning.BUDGETS["tiny"], seed, None)
    (run / "final").mkdir(parents=True)
    (run / "config.toml").write_text(cfg.to_toml())
    gen = torch.Generator().manual_seed(seed)
    for g in task.feature_groups(cfg):
        ddpg = agent_config(cfg, g.name)
        # a small memory, but the stage's own learning_starts (the loader must accept them)
        ddpg = dataclasses.replace(ddpg, memory_size=max(ddpg.learning_starts, ddpg.batch_size))
        agent = DDPG(g.dim, ddpg, seed)
        with torch.no_grad():
            for p in agent.actor_target.parameters():
                p.add_(0.05 * torch.randn(p.shape, generator=gen))
        agent.save(run / "final" / f"{g.name}.pt", include_replay=False)
    (run / "final" / "training.json").write_text(json.dumps({"env_steps": 200, "episodes": 3}))
    return run


def fake_reproduce(out, stages, seeds=(11, 12)):
    """A reproduce output: runs/seed{i}/STAGE for each seed, and its report.json."""
    runs = {}
    for i, s in enumerate(seeds):
        for stage in stages:
            fake_run(out / "runs" / f"seed{i}" / stage, stage, s + i)
            runs[f"seed{i}/{stage}"] = f"runs/seed{i}/{stage}"
    runs["budget2x/single_leader"] = "runs/seed0/single_leader"  # reused, stored once
    report = {"runs": runs, "train_seeds": list(seeds), "budget": "tiny", "seed": 5}
    (out / "report.json").write_text(json.dumps(report))
    return out


def observations(agent, n=257, seed=0):
    return np.random.default_rng(seed).uniform(-1, 1, (n, agent.obs_dim)).astype(np.float32)


@pytest.mark.parametrize("stage", ["single_leader", "leaders_followers"])
def test_exported_actors_act_bit_identically(tmp_path, stage):
    run = fake_run(tmp_path / "run", stage, 3)
    export_actors(run, tmp_path / "actors", init_from="seed0/parent")
    assert is_actor_dir(tmp_path / "actors") and not is_actor_dir(run)
    before, after = load_agents(run), load_agents(tmp_path / "actors")
    assert (
        sorted(before)
        == sorted(after)
        == sorted(
            g.name
            for g in task.feature_groups(
                planning.stage_config(stage, planning.BUDGETS["tiny"], 3, None)
            )
        )
    )
    for group, agent in before.items():
        obs = observations(agent)
        want = agent.policy_directions(obs, target=True)  # the run evaluates its target actor
        assert np.array_equal(after[group].policy_directions(obs), want)
        assert np.array_equal(after[group].policy_directions(obs, target=True), want)
        assert not np.array_equal(agent.policy_directions(obs), want)
        assert (tmp_path / "actors" / f"{group}.npz").stat().st_size < 200_000
    text = (tmp_path / "actors" / "config.toml").read_text()
    assert 'init_from = "seed0/parent"' in text and str(tmp_path) not in text


def test_a_damaged_actor_is_refused_by_name_in_one_line(tmp_path, capsys):
    export_actors(fake_run(tmp_path / "run", "single_leader", 1), tmp_path / "actors")
    path = tmp_path / "actors" / "leader.npz"
    data = bytearray(path.read_bytes())
    data[len(data) // 2] ^= 0x01
    path.write_bytes(bytes(data))
    with pytest.raises(ManifestError, match=r"leader\.npz is damaged"):
        load_actors(tmp_path / "actors")
    code = cli.main(["evaluate", str(tmp_path / "actors"), "--out", str(tmp_path / "ev")])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and "leader.npz is damaged" in err[0]
    assert not (tmp_path / "ev").exists()


def test_an_exported_budget_multiple_names_the_run_it_continues_by_key(tmp_path):
    src = fake_reproduce(tmp_path / "rep", ["single_leader", "leaders_cil"], seeds=(11,))
    run = fake_run(src / "runs" / "budget2x" / "leaders_cil", "leaders_cil", 11)
    cfg = planning.stage_config(
        "leaders_cil", planning.BUDGETS["tiny"], 11, None, src / "runs" / "seed0" / "leaders_cil"
    )
    (run / "config.toml").write_text(cfg.to_toml())
    report = json.loads((src / "report.json").read_text())
    report["runs"]["budget2x/leaders_cil"] = "runs/budget2x/leaders_cil"
    (src / "report.json").write_text(json.dumps(report))
    pretrained.export_set(src, tmp_path / "set")
    text = (tmp_path / "set" / "budget2x" / "leaders_cil" / "config.toml").read_text()
    assert 'continue_from = "seed0/leaders_cil"' in text and str(tmp_path) not in text
    first = (tmp_path / "set" / "seed0" / "leaders_cil" / "config.toml").read_text()
    assert 'continue_from = ""' in first


def test_a_set_round_trips_and_refuses_a_changed_manifest(tmp_path):
    src = fake_reproduce(tmp_path / "rep", ["single_leader", "leaders_cil"])
    pset = pretrained.export_set(src, tmp_path / "set")
    assert pset.train_seeds == (11, 12) and pset.budget == "tiny"
    assert pset.run("leaders_cil") == tmp_path / "set" / "seed0" / "leaders_cil"
    assert pset.run("budget2x/single_leader") == pset.run("seed0/single_leader")
    assert not (tmp_path / "set" / "budget2x").exists()
    cfg = (tmp_path / "set" / "seed1" / "leaders_cil" / "config.toml").read_text()
    assert 'init_from = "seed1/single_leader"' in cfg
    with pytest.raises(CrestrlError, match="no run 'seed2/leaders_cil'"):
        pset.run("seed2/leaders_cil")
    a = load_agents(src / "runs" / "seed1" / "leaders_cil")["leader"]
    b = load_agents(pset.run("seed1/leaders_cil"))["leader"]
    obs = observations(a)
    assert np.array_equal(a.policy_directions(obs, True), b.policy_directions(obs))
    # a manifest rewritten to match a changed file no longer matches the index
    manifest = tmp_path / "set" / "seed1" / "leaders_cil" / "manifest.json"
    manifest.write_text(manifest.read_text().replace('"format": 1', '"format": 1 '))
    with pytest.raises(ManifestError, match=r"differs from pretrained\.json"):
        pretrained.load_set(tmp_path / "set")


def test_a_set_with_a_changed_file_is_refused_before_any_work(tmp_path, capsys):
    src = fake_reproduce(tmp_path / "rep", ["single_leader"], seeds=(4,))
    pretrained.export_set(src, tmp_path / "set")
    (tmp_path / "set" / "seed0" / "single_leader" / "config.toml").write_text("seed = 1\n")
    code = cli.main(
        [
            "reproduce",
            "fig4",
            "--budget",
            "tiny",
            "--pretrained-dir",
            str(tmp_path / "set"),
            "--out",
            str(tmp_path / "out"),
        ]
    )
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and "config.toml has" in err[0]
    assert not (tmp_path / "out").exists()


def test_nothing_shipped_is_one_line(tmp_path, monkeypatch, capsys):
    assert (pretrained.PACKAGE_SET.parent / "README.md").is_file()
    monkeypatch.setattr(pretrained, "PACKAGE_SET", tmp_path / "agents")
    for argv in (
        ["evaluate", "--pretrained", "single_leader", "--out", str(tmp_path / "ev")],
        ["reproduce", "all", "--pretrained", "--out", str(tmp_path / "rep")],
    ):
        assert cli.main(argv) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and "no trained agents are shipped" in err[0], argv
    assert cli.main(["evaluate", "--pretrained", "single_leader"]) == 2
    assert "needs --out" in capsys.readouterr().err


def test_evaluate_pretrained_stage(tmp_path, capsys):
    src = fake_reproduce(tmp_path / "rep", ["single_leader"], seeds=(4,))
    pretrained.export_set(src, tmp_path / "set")
    argv = [
        "evaluate",
        "--pretrained",
        "single_leader",
        "--pretrained-dir",
        str(tmp_path / "set"),
        "--out",
        str(tmp_path / "ev"),
        "--episodes",
        "2",
        "--quiet",
    ]
    assert cli.main(argv) == 0, capsys.readouterr().err
    summary = json.loads((tmp_path / "ev" / "summary.json").read_text())
    assert summary["episodes"] == 2 and "direction_error_deg" in summary


@pytest.mark.slow
def test_reproduce_pretrained_evaluates_without_training(tmp_path, monkeypatch, capsys):
    src = fake_reproduce(tmp_path / "rep", ["single_leader", "leaders_cil", "leaders_coa"])
    pretrained.export_set(src, tmp_path / "set")

    def no_training(*args, **kwargs):
        raise AssertionError("reproduce --pretrained trained a run")

    monkeypatch.setattr("crestrl.training.trainer.train_run", no_training)
    out = tmp_path / "out"
    argv = [
        "reproduce",
        "fig5",
        "--budget",
        "tiny",
        "--pretrained-dir",
        str(tmp_path / "set"),
        "--out",
        str(out),
    ]
    assert cli.main(argv) == 0, capsys.readouterr().err
    assert not (out / "runs").exists()
    report = json.loads((out / "report.json").read_text())
    assert report["pretrained"]["budget"] == "tiny" and report["train_seeds"] == [11, 12]
    assert report["runs"]["seed1/leaders_coa"] == "pretrained:seed1/leaders_coa"
    seeds = {c["train"] for c in report["claims_by_seed"]}
    assert seeds == {"seed0", "seed1"}
    policies = {c["policy"] for c in report["claims"]}
    assert any("3.1 network unchanged" in p for p in policies)
    assert any("fine-tuned" in p for p in policies)
    for name in ("report.md", "report.json"):
        assert str(tmp_path) not in (out / name).read_text()
    # the fake source report decided nothing, so nothing was compared
    assert report["source_check"]["compared"] == 0
    assert (
        "## Against the report this pretrained set was exported from"
        in (out / "report.md").read_text()
    )
    # against a source that decided the same verdicts, one of them reversed
    ours = report_mod.verdicts(report)
    key = next(k for k, v in ours.items() if v["holds"] is not None)
    source = {k: dict(v) for k, v in ours.items()}
    source[key]["holds"] = not source[key]["holds"]
    check = report_mod.append_source_check(out, {"budget": "full", "seed": 1, "verdicts": source})
    assert check["compared"] == len(ours) and check["same_verdict"] == len(ours) - 1
    assert check["same_numbers"] == len(ours)
    assert [d["verdict"] for d in check["differ"]] == [key]
    md = (out / "report.md").read_text()
    assert md.count("## Against the report") == 1 and "## Summary" in md
    assert f"| {key} |" in md and "numbers are not expected to match" in md
    assert json.loads((out / "report.json").read_text())["source_check"] == check
    # the set holds two seeds: asking for another number is refused
    argv += ["--force", "--train-seeds", "3"]
    assert cli.main(argv) == 2
    assert "holds 2 training seed(s)" in capsys.readouterr().err


def _report(holds, summary="x"):
    return {
        "claims": [{"id": "3.1-arrival", "policy": "learned", "holds": holds, "summary": summary}],
        "claims_by_seed": [
            {
                "train": "seed0",
                "id": "3.1-arrival",
                "policy": "learned",
                "holds": holds,
                "summary": summary,
            }
        ],
        "budget_study": [
            {
                "claim": "3.2-slower",
                "policy": "learned",
                "holds_1x": True,
                "summary_1x": "a",
                "holds_2x": None,
                "summary_2x": "b",
            }
        ],
    }


def test_verdicts_are_keyed_over_seeds_per_seed_and_per_budget():
    found = report_mod.verdicts(_report(True))
    assert set(found) == {
        "3.1-arrival | learned",
        "seed0 | 3.1-arrival | learned",
        "budget 1x | 3.2-slower | learned",
        "budget 2x | 3.2-slower | learned",
    }
    assert found["budget 2x | 3.2-slower | learned"] == {"holds": None, "summary": "b"}


def test_compare_verdicts_counts_equal_ones_and_lists_every_changed_one():
    same = report_mod.compare_verdicts(
        report_mod.verdicts(_report(True)), report_mod.verdicts(_report(True))
    )
    assert (same["compared"], same["same_verdict"], same["same_numbers"]) == (4, 4, 4)
    assert same["differ"] == []
    # a flipped verdict is listed with both summaries; a changed number alone is only counted
    ours = report_mod.verdicts(_report(False, "y"))
    flipped = report_mod.compare_verdicts(ours, report_mod.verdicts(_report(True)))
    assert (flipped["same_verdict"], flipped["same_numbers"]) == (2, 2)
    assert {d["verdict"] for d in flipped["differ"]} == {
        "3.1-arrival | learned",
        "seed0 | 3.1-arrival | learned",
    }
    assert (
        flipped["differ"][0]["summary"] == "y" and flipped["differ"][0]["reference_summary"] == "x"
    )
    numbers = report_mod.compare_verdicts(
        report_mod.verdicts(_report(True, "y")), report_mod.verdicts(_report(True))
    )
    assert (numbers["same_verdict"], numbers["same_numbers"]) == (4, 2)
    # verdicts only one side decides are counted, not compared
    fewer = dict(ours)
    fewer.pop("budget 2x | 3.2-slower | learned")
    fewer["seed1 | 3.1-arrival | learned"] = {"holds": True, "summary": "z"}
    part = report_mod.compare_verdicts(fewer, report_mod.verdicts(_report(False, "y")))
    assert (part["compared"], part["not_evaluated_here"], part["not_in_reference"]) == (3, 1, 1)
    assert part["same_verdict"] == 3
