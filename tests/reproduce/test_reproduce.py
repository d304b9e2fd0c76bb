"""`crestrl reproduce all --budget tiny --train-seeds 2`: every figure, the report with its
per-seed rows and budget study, and the videos are written; the exported set reproduces the
verdicts without training."""

import json
import subprocess
import sys
from pathlib import Path

import pytest

from crestrl.errors import ConfigError
from crestrl.reproduce import STAGES, parse_runs, stages_for


def test_stages_come_after_the_stages_they_start_from():
    order = stages_for(["fig4", "fig5", "fig6", "videos"])
    assert set(order) == set(STAGES) - set()  # every stage is needed by some figure
    for i, name in enumerate(order):
        init = STAGES[name].init
        assert init is None or order.index(init) < i


def test_a_given_run_needs_no_stage_before_it():
    assert stages_for(["fig5"]) == ["single_leader", "leaders_cil", "leaders_coa"]
    assert stages_for(["fig5"], given={"leaders_cil", "leaders_coa"}) == [
        "leaders_cil",
        "leaders_coa",
    ]
    # a stage that is not given still brings what it starts from
    assert stages_for(["fig5"], given={"leaders_cil"}) == [
        "leaders_cil",
        "single_leader",
        "leaders_coa",
    ]


def test_runs_must_name_a_stage_and_a_finished_run(tmp_path):
    with pytest.raises(ConfigError, match="NAME=RUN"):
        parse_runs(["nonsense=somewhere"])
    with pytest.raises(ConfigError, match="not a finished training run"):
        parse_runs([f"single_leader={tmp_path}"])


@pytest.mark.parametrize(
    ("flags", "said"),
    [
        (["--jobs", "2"], "need --executor local or ray"),
        (["--executor", "local", "--address", "h:1"], "options of --executor ray"),
        (["--executor", "ray", "--jobs", "2"], "--jobs sets the local pool"),
        (["--executor", "ray", "--listen", "127.0.0.2"], "on every interface of this machine"),
        (["--listen-all-interfaces-i-understand"], "need --executor local or ray"),
    ],
)
def test_executor_options_that_do_not_fit_are_one_line(tmp_path, capsys, flags, said):
    from crestrl.cli import main

    out = tmp_path / "rep"
    assert main(["reproduce", "fig5", "--budget", "tiny", "--out", str(out), *flags]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and said in err[0], err
    assert not out.exists()


@pytest.mark.slow
def test_reproduce_all_tiny_writes_report_figures_and_videos(tmp_path):
    out = tmp_path / "rep"
    argv = [sys.executable, "-m", "crestrl", "reproduce", "all", "--budget", "tiny"]
    proc = subprocess.run(
        [*argv, "--train-seeds", "2", "--out", str(out)],
        capture_output=True,
        text=True,
        timeout=1800,
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    report = json.loads((out / "report.json").read_text())
    ids = {c["id"] for c in report["claims"]}
    assert {"3.1-directions", "3.1-arrival", "3.1-arrival-paired"} <= ids
    assert {"3.2-slower", "3.2-cluster", "3.2-arrive"} <= ids
    assert {"3.3-lead", "3.3-group", "3.3-leaders-arrive", "3.3-all-arrive"} <= ids
    policies = {c["policy"].split(",")[0] for c in report["claims"]}
    assert {"learned", "rule"} <= policies
    for c in report["claims"]:
        assert c["holds"] in (True, False, None) and c["numbers"]
    md = (out / "report.md").read_text()
    assert "| claim |" in md
    assert str(tmp_path) not in md and str(tmp_path) not in (out / "report.json").read_text()
    # every learned claim once per training seed, and over both
    assert len(report["train_seeds"]) == 2
    by_seed = report["claims_by_seed"]
    learned = [c for c in report["claims"] if c["policy"] != "rule" and "rule," not in c["policy"]]
    assert learned and len(by_seed) == 2 * len(learned)
    for c in learned:
        assert c["numbers"]["seeds"] == 2 and "of 2 seeds" in c["summary"]
    assert "| all 2 training seeds |" in md and "| | seed1 |" in md
    # the budget study: every learned 3.2 / 3.3 claim at 1x, 2x, 4x, 8x and 16x
    study = report["budget_study"]
    assert {r["claim"] for r in study} == {
        "3.2-slower",
        "3.2-cluster",
        "3.2-arrive",
        "3.3-lead",
        "3.3-group",
        "3.3-leaders-arrive",
        "3.3-all-arrive",
    }
    assert all(r["moves"] for r in study)
    assert (
        "## Does training longer move" in md and "| 1x | 2x | 4x | 8x | 16x | training more |" in md
    )
    assert "| | seed0 at 2x budget |" in md
    assert (out / "budget" / "budget_measures.png").stat().st_size > 1000
    assert "budget/budget_measures.png" in md
    assert "100,000 episodes" in md
    for key in ("seed1/leaders_coa", "budget2x/leaders_coa", "budget16x/leaders_followers"):
        assert report["runs"][key] == f"runs/{key}"
    assert report["runs"]["budget2x/single_leader"] == "runs/seed0/single_leader"
    # the fields control: the C3a stages on the paper's fields, the rest the first seed's
    assert report["runs"]["paperfields/leaders_coa"] == "runs/paperfields/leaders_coa"
    assert report["runs"]["paperfields/leaders_cil"] == "runs/seed0/leaders_cil"
    assert all("control_paperfields" in r for r in study)
    assert "1x on the paper's fields |" in md
    # the gamma comparison: each seed's 3.2 stages again at gamma 1, the rest the seed's own
    for i in (0, 1):
        assert report["runs"][f"gamma1-seed{i}/leaders_coa"] == f"runs/gamma1-seed{i}/leaders_coa"
        assert report["runs"][f"gamma1-seed{i}/single_leader"] == f"runs/seed{i}/single_leader"
    gamma = report["gamma_study"]
    assert [r["train"] for r in gamma["seeds"]] == ["seed0", "seed1"]
    assert gamma["seeds_compared"] == 2 and gamma["favours"] in ("default", "gamma1", "neither")
    assert {c["train"] for c in report["gamma_claims"]} == {"gamma1-seed0", "gamma1-seed1"}
    assert "## The paper's gamma = 1 beside ours" in md and "| leaders_coa at gamma 1 |" in md
    assert (out / "budget" / "gamma_seeds.csv").exists()
    # the time, training and evaluation apart, and each evaluated part's
    assert report["training_minutes"] > 0 and report["evaluation_minutes"] > 0
    assert "fig6-seed0" in report["parts_minutes"] and "(training " in md
    for png in (
        "fig4/fig4_directions.png",
        "figS1/figS1_arrival_steps.png",
        "fig5/fig5_snapshots.png",
        "fig5/fig5_metrics.png",
        "fig6/fig6_snapshots.png",
        "fig6/fig6_metrics.png",
    ):
        assert (out / png).stat().st_size > 1000, png
        assert png.split("/")[1] in md
    for data in (
        "fig4/directions.csv",
        "figS1/arrivals.csv",
        "fig5/episodes.csv",
        "fig6/episodes.csv",
        "fig6/leaders_removed.csv",
        "fig5/claims.json",
        "fig6/claims.json",
    ):
        assert (out / data).exists(), data
    videos = sorted(p.name for p in (out / "videos").iterdir())
    for name in ("S1_leaders_cil", "S2_leaders_coa"):
        assert f"{name}.mp4" in videos and f"{name}.gif" in videos
    assert sum(n.startswith(("S4", "S5", "S6", "S7")) and n.endswith(".mp4") for n in videos) == 4
    # S3 is the agent-based model beside the learned agents, not a copy of S4
    s3 = (out / "videos" / "S3_leaders_followers.mp4").read_bytes()
    assert s3 != (out / "videos" / "S4_leaders_followers_mixed.mp4").read_bytes()
    # each video's trajectory beside it, with its config, for `crestrl view`
    for name in ("S1_leaders_cil", "S2_leaders_coa", "S3_leaders_followers_agent_based"):
        assert f"{name}.npz" in videos and f"{name}.toml" in videos
    assert sum(n.startswith(("S4", "S5", "S6", "S7")) and n.endswith(".npz") for n in videos) == 4
    for stage in STAGES:
        for prefix in ("seed0", "seed1"):
            assert (out / "runs" / prefix / stage / "config.toml").exists()
    # a second run into the same directory needs --force, then reuses the trained stages
    again = subprocess.run([*argv, "--out", str(out)], capture_output=True, text=True)
    assert again.returncode == 2 and "--force" in again.stderr
    assert len(again.stderr.strip().splitlines()) == 1
    # the exported actors give the same verdicts with no training
    exported = subprocess.run(
        [
            sys.executable,
            "-m",
            "crestrl",
            "export-pretrained",
            str(out),
            "--out",
            str(tmp_path / "set"),
        ],
        capture_output=True,
        text=True,
    )
    assert exported.returncode == 0, exported.stderr[-3000:]
    out2 = tmp_path / "pre"
    targets = ["fig4", "figS1", "fig5"]
    proc = subprocess.run(
        [
            *argv[:4],
            *targets,
            *argv[5:],
            "--pretrained-dir",
            str(tmp_path / "set"),
            "--out",
            str(out2),
        ],
        capture_output=True,
        text=True,
        timeout=1200,
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert not (out2 / "runs").exists()
    again = json.loads((out2 / "report.json").read_text())

    def verdicts(rep):
        return [
            (c["id"], c["policy"], c["train"], c["holds"], c["summary"])
            for c in rep["claims_by_seed"]
            if c["id"].startswith(("3.1", "3.2"))
        ]

    assert verdicts(again) and verdicts(again) == verdicts(report)
    # the exported set holds the gamma comparison's runs, evaluated under the budget target
    index = json.loads((tmp_path / "set" / "pretrained.json").read_text())
    assert index["runs"]["gamma1-seed1/leaders_coa"] == "gamma1-seed1/leaders_coa"
    assert index["runs"]["gamma1-seed1/single_leader"] == "seed1/single_leader"


def _outputs(out):
    """The rows, figures and claims of a reproduce output, without its timings and log."""
    files = {
        str(p.relative_to(out)): p.read_bytes()
        for p in sorted(out.rglob("*"))
        if p.is_file() and p.suffix in (".csv", ".png") and "parts" not in p.parts
    }
    report = json.loads((out / "report.json").read_text())
    return files, report["claims"]


@pytest.mark.slow
def test_an_evaluated_part_is_kept_and_gives_the_same_report_again(tmp_path):
    """A second invocation into the same DIR reuses the parts evaluated before, with exactly
    the rows, figures and claims that evaluating them gave; a part kept under another key
    (other policies, budget, seed or code) is evaluated again."""
    from crestrl.reproduce import reproduce

    out = tmp_path / "rep"
    first = reproduce(["fig5", "fig6"], out, budget="tiny", seed=5, learned=False)
    assert not any("evaluated before" in line for line in first["log"])
    assert {p.name for p in (out / "parts").iterdir()} == {"fig5-rule", "fig6-rule"}
    before = _outputs(out)
    again = reproduce(["fig5", "fig6"], out, budget="tiny", seed=5, learned=False, force=True)
    assert sum("evaluated before" in line for line in again["log"]) == 2
    assert _outputs(out) == before
    # a reused part keeps the minutes its evaluation took
    assert again["parts_minutes"] == first["parts_minutes"] and first["parts_minutes"]["fig6-rule"]
    # a part of another key is not reused
    part = out / "parts" / "fig6-rule" / "part.json"
    part.write_text(part.read_text().replace('"key": "', '"key": "0', 1))
    third = reproduce(["fig5", "fig6"], out, budget="tiny", seed=5, learned=False, force=True)
    assert [ln for ln in third["log"] if "evaluated before" in ln] == [
        "part fig5-rule: evaluated before, kept in parts/fig5-rule"
    ]
    assert _outputs(out) == before


def test_the_part_key_follows_what_decides_the_episodes(tmp_path):
    from crestrl.reproduce.parts import part_key
    from crestrl.reproduce.planning import BUDGETS, scaled

    run = tmp_path / "run"
    (run / "final").mkdir(parents=True)
    (run / "config.toml").write_text("seed = 1\n")
    (run / "final" / "leader.pt").write_bytes(b"weights")
    tiny = BUDGETS["tiny"]
    key = part_key("fig5-seed0", {"leaders_coa": run}, tiny, 5)
    assert key == part_key("fig5-seed0", {"leaders_coa": run}, tiny, 5)
    assert key != part_key("fig5-seed0", {"leaders_coa": run}, tiny, 6)
    assert key != part_key("fig5-seed0", {"leaders_coa": run}, scaled(tiny, 2), 5)
    assert key != part_key("fig5-seed1", {"leaders_coa": run}, tiny, 5)
    (run / "final" / "leader.pt").write_bytes(b"other weights")
    assert key != part_key("fig5-seed0", {"leaders_coa": run}, tiny, 5)


def test_the_code_digest_leaves_out_what_only_presents_the_episodes(tmp_path):
    import shutil

    import crestrl
    from crestrl.reproduce.parts import _code_digest as cached

    _code_digest = cached.__wrapped__  # of the files as they are now, not as first read
    root = tmp_path / "crestrl"
    shutil.copytree(Path(crestrl.__file__).parent, root, ignore=shutil.ignore_patterns("*.pyc"))
    key = _code_digest(root)
    page = root / "reproduce" / "report_page.py"
    page.write_text(page.read_text() + "\n# a new caption\n")
    assert _code_digest(root) == key
    cases = root / "reproduce" / "cases.py"
    cases.write_text(cases.read_text() + "\n# another episode\n")
    assert _code_digest(root) != key
    config = root / "configs" / "leaders_coa.toml"
    before = _code_digest(root)
    config.write_text(config.read_text() + "\n")
    assert _code_digest(root) != before


def test_what_runs_the_episodes_imports_nothing_that_only_presents_them():
    """The digest may leave the presentation out only while the episodes cannot depend on it."""
    from crestrl.reproduce.parts import PRESENTATION

    code = (
        "import sys, crestrl.reproduce.parts, crestrl.reproduce.cases, crestrl.reproduce.planning, "
        "crestrl.training.actors, crestrl.experiments.simulate\n"
        "print('\\n'.join(m for m in sys.modules if m.startswith('crestrl')))"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr[-2000:]
    loaded = {m.removeprefix("crestrl.").replace(".", "/") for m in proc.stdout.split()}
    assert {"reproduce/parts", "reproduce/cases", "world/world"} <= loaded
    found = [m for m in loaded for p in PRESENTATION if (m + ".py").startswith(p) or m + "/" == p]
    assert found == []
