"""report.md from report.json: the summary matrix, a section per claim with why it fails,
and ``crestrl reproduce report`` writing the page again."""

import json

import pytest

from crestrl import cli
from crestrl.reproduce.claims import Verdict
from crestrl.reproduce.report import claim, report_json, write_report
from crestrl.reproduce.report_page import _MODEL_PAGES, WHY, report_md, slug

META = {
    "budget": "tiny",
    "seed": 3,
    "train_seeds": [11, 12],
    "targets": ["fig6"],
    "pretrained": None,
    "wall_minutes": 2.0,
}
PAPER = "rule, paper's follower rule"
OPTION = "rule, followers sense leader C3a (option)"

YES, NO = "✓\u00a0holds", "✗\u00a0**fails**"  # the marks, with a no-break space


def _report(lead_paper, lead_option, group=None):
    claims = [
        claim(Verdict("3.3-lead", lead_paper, {"pairs": 8}, "paired test", "paper numbers"), PAPER),
        claim(Verdict("3.3-lead", lead_option, {"pairs": 8}, "paired test", "option nums"), OPTION),
        claim(Verdict("3.3-group", group, {"n": 3}, "clusters", "3 episodes: too few"), PAPER),
    ]
    for i, holds in enumerate((True, lead_paper)):
        v = Verdict("3.3-lead", holds, {"pairs": 8}, "paired test", f"seed {i} numbers")
        claims.append(claim(v, "learned, paper's follower rule", train=f"seed{i}"))
    return report_json(claims, META)


def _section(md, cid):
    start = md.index(f"### {cid}:")
    end = md.find("\n### ", start + 1)
    return md[start : end if end > 0 else None]


def test_the_summary_counts_and_marks_each_claim_for_each_policy():
    md = report_md(_report(lead_paper=False, lead_option=True))
    assert "Of the 4 verdicts, **1 hold**: 1 of 3 for the agent-based model, 0 of 1" in md
    rows = [line for line in md.splitlines() if line.startswith("| [3.3-")]
    assert rows[0].endswith(f"| paper's follower rule | {NO} | {NO}: 1 of 2 seeds hold |")
    assert rows[1].endswith(f"| followers sense leader C3a (option) | {YES} | - |")
    assert rows[2].endswith("| paper's follower rule | n/a | - |")  # too few to decide
    # each claim links to its section, whose heading gives that anchor
    heading = next(line for line in md.splitlines() if line.startswith("### 3.3-lead:"))
    assert f"(#{slug(heading.removeprefix('### '))})" in rows[0]


def test_why_is_given_only_where_a_claim_fails_and_links_its_explanation():
    failing = _section(report_md(_report(lead_paper=False, lead_option=True)), "3.3-lead")
    assert failing.count("**Why it fails**") == 1
    assert f"**Why it fails** ({PAPER}; learned, paper's follower rule):" in failing
    assert "fifteen followers attract each other" in failing
    assert "(where_claims_hold.md)" in failing and "(../model/collective.md#model-2.10)" in failing
    # reversed: the option fails, the paper's rule holds; no reason is written for the option
    reversed_ = _section(report_md(_report(lead_paper=True, lead_option=False)), "3.3-lead")
    assert f"**Why it fails** ({OPTION}): not analysed on these pages" in reversed_
    assert "fifteen followers" not in reversed_
    holding = _section(report_md(_report(lead_paper=True, lead_option=True)), "3.3-lead")
    assert "Why it fails" not in holding
    # too little data is n/a, not a failure to explain
    assert "Why it fails" not in _section(report_md(_report(True, True)), "3.3-group")


def test_each_seed_sits_below_its_policy_with_the_seeds_verdict():
    md = _section(report_md(_report(lead_paper=False, lead_option=True)), "3.3-lead")
    lines = md.splitlines()
    i = lines.index(
        "| learned, paper's follower rule | all 2 training seeds | 1 of 2 hold | ✗\u00a0**fails** |"
    )
    assert lines[i + 1] == f"| | seed0 | seed 0 numbers | {YES} |"
    assert lines[i + 2] == f"| | seed1 | seed 1 numbers | {NO} |"
    # the agent-based model comes first
    assert lines.index(f"| {PAPER} | - | paper numbers | {NO} |") < i


def test_every_reason_names_model_sections_the_page_links():
    for cid, entries in WHY.items():
        for _, text in entries:
            for section in __import__("re").findall(r"\{model:([\d.]+)\}", text):
                assert section in _MODEL_PAGES, (cid, section)


def test_reproduce_report_writes_the_page_again_from_the_json(tmp_path, capsys):
    out = tmp_path / "rep"
    out.mkdir()
    (out / "report.json").write_text(json.dumps(_report(False, True)))
    assert cli.main(["reproduce", "report", "--out", str(out)]) == 0
    assert (out / "report.md").read_text() == report_md(_report(False, True))
    assert write_report(out) == out / "report.md"


@pytest.mark.parametrize(
    "argv, said",
    [
        (["report", "fig6"], "target report runs alone"),
        (["report", "--budget", "tiny"], "takes no --budget"),
        (["report"], "does not exist"),
    ],
)
def test_reproduce_report_refuses_in_one_line(tmp_path, capsys, argv, said):
    out = tmp_path / "rep"
    assert cli.main(["reproduce", *argv, "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert said in err and len(err.strip().splitlines()) == 1
    assert not out.exists()


def test_a_broken_report_json_is_refused_and_the_page_is_kept(tmp_path, capsys):
    out = tmp_path / "rep"
    out.mkdir()
    (out / "report.json").write_text('{"claims": [')
    (out / "report.md").write_text("kept")
    assert cli.main(["reproduce", "report", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "is not the report.json of a crestrl reproduce run" in err
    assert len(err.strip().splitlines()) == 1
    assert (out / "report.md").read_text() == "kept"
