"""The kept results and the shipped agents belong together: docs/results names no machine's
paths and no file outside the project, the shipped set is the one its report was made from,
and its first 3.1 actor gives the report's direction error again."""

import json
import re
from pathlib import Path

import pytest

from crestrl import cli
from crestrl.reproduce import pretrained
from crestrl.reproduce.report import compare_verdicts, verdicts

ROOT = Path(__file__).resolve().parents[2]
RESULTS = ROOT / "docs" / "results"
TEXT = (".md", ".json", ".csv", ".toml", ".txt", ".html", ".py", ".rst", ".yaml")
# an absolute path of a POSIX or Windows machine
ABSOLUTE = re.compile(r"(?<![\w.:/])(/(home|work|tmp|root|Users|usr|var|opt|mnt)/|[A-Z]:\\)")


def _text_files(*roots: Path) -> list[Path]:
    return [p for r in roots for p in r.rglob("*") if p.is_file() and p.suffix in TEXT]


def test_no_absolute_path_in_the_docs():
    """Every page, kept result, tutorial and extension under docs/ (not the build output)
    names runs relative to their output directory, never by a path of this machine."""
    files = [
        p for p in _text_files(ROOT / "docs") if "_build" not in p.relative_to(ROOT / "docs").parts
    ]
    assert any(RESULTS in p.parents for p in files)
    hits = [
        f"{p.relative_to(ROOT)}: {m.group(0)}"
        for p in files
        for m in [ABSOLUTE.search(p.read_text(errors="replace"))]
        if m
    ]
    assert not hits, hits


def test_no_citation_of_notes_outside_the_project():
    roots = [ROOT / "src", ROOT / "docs"]
    files = [*_text_files(*roots), *(ROOT / "src").rglob("*.py"), ROOT / "README.md"]
    assert not [p for p in files if "MODEL_NOTES" in p.read_text(errors="replace")]


def test_the_shipped_set_is_the_one_the_report_was_made_from():
    pset = pretrained.load_set(pretrained.PACKAGE_SET)  # every manifest and file checked
    report = json.loads((RESULTS / "report.json").read_text())
    assert list(pset.train_seeds) == report["train_seeds"]
    assert len(pset.train_seeds) == 3
    assert pset.budget == report["budget"] == "full"
    seeds = {key.split("/")[0] for key in report["runs"]}
    for key in report["runs"]:
        assert key in pset.runs, key
    assert {f"seed{i}" for i in range(3)} <= seeds
    for row in report["training"]:
        shipped = pretrained.training_info(pset.runs[row["run"]])
        assert shipped.get("env_steps") == row["world_steps"], row["run"]


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_a_shipped_31_actor_gives_the_reported_direction_error(tmp_path, capsys, seed):
    report = json.loads((RESULTS / "report.json").read_text())
    reported = next(
        c
        for c in report["claims_by_seed"]
        if c["id"] == "3.1-directions" and c["train"] == f"seed{seed}"
    )
    argv = [
        "evaluate",
        "--pretrained",
        f"seed{seed}/single_leader",
        "--out",
        str(tmp_path / "ev"),
        "--episodes",
        "8",
        "--quiet",
    ]
    assert cli.main(argv) == 0, capsys.readouterr().err
    summary = json.loads((tmp_path / "ev" / "summary.json").read_text())
    # Equal to 1e-9 on the CPU that wrote the report; float32 products round differently on
    # other instruction sets (1e-7 deg apart on an AVX2-only CPU), while another training of
    # the same stage lands about 0.4 deg away, so 1e-5 still names the shipped actor.
    assert summary["direction_error_deg"] == pytest.approx(
        reported["numbers"]["direction_error_deg"], abs=1e-5
    )


def test_the_shipped_set_records_the_verdicts_of_its_report():
    pset = pretrained.load_set(pretrained.PACKAGE_SET)
    report = json.loads((RESULTS / "report.json").read_text())
    assert pset.source is not None
    assert pset.source["verdicts"] == verdicts(report)
    trained = json.loads((RESULTS / "report_trained.json").read_text())
    assert pset.source["verdicts"] == verdicts(trained)
    assert (pset.source["budget"], pset.source["seed"]) == (report["budget"], report["seed"])


def test_the_kept_report_gives_the_training_runs_verdicts_again():
    """docs/results is the shipped set evaluated without training; the run that trained it
    decided the same verdicts with the same numbers."""
    report = json.loads((RESULTS / "report.json").read_text())
    trained = json.loads((RESULTS / "report_trained.json").read_text())
    assert report["pretrained"] and not trained["pretrained"]
    check = compare_verdicts(verdicts(report), verdicts(trained))
    assert check["compared"] == len(verdicts(trained)) > 100
    assert check["same_verdict"] == check["same_numbers"] == check["compared"]
    kept = dict(report["source_check"])
    source = kept.pop("source")
    assert kept == check
    assert source == {
        "budget": trained["budget"],
        "seed": trained["seed"],
        "verdicts": len(verdicts(trained)),
    }


def test_the_kept_3_3_rows_give_the_reports_agent_based_verdicts_again():
    """The claim functions, thresholds included, decide the kept rows of fig6 as the report
    says: the test, the verdict and the numbers of each agent-based 3.3 claim."""
    from crestrl.reproduce.planning import BUDGETS
    from crestrl.reproduce.report import read_rows
    from crestrl.reproduce.run import claims_33

    report = json.loads((RESULTS / "report.json").read_text())
    rows = read_rows(RESULTS / "fig6" / "episodes.csv")
    removed = read_rows(RESULTS / "fig6" / "leaders_removed.csv")
    rule = [r for r in rows if r["policy"] == "rule"]
    rule_removed = [r for r in removed if r["policy"] == "rule"]
    for r in (*rule, *rule_removed):
        r["train"] = ""  # an empty cell reads back as None
    found = {(c.id, c.policy): c for c in claims_33(rule, rule_removed, BUDGETS["full"])}
    kept = [c for c in report["claims"] if c["policy"].startswith("rule") and "3.3" in c["id"]]
    assert len(kept) == len(found) == 8
    for c in kept:
        mine = found[(c["id"], c["policy"])]
        assert (mine.test, mine.holds, mine.summary) == (c["test"], c["holds"], c["summary"])


def test_the_kept_report_is_what_report_md_writes_and_links_what_exists():
    """report.md is report_md of the kept report.json, every word (so it cannot drift); every
    failing 3.3 claim links the page on where the claims hold, and every model section it
    links is a heading of the model page."""
    from crestrl.reproduce.report_page import _MODEL_PAGES, CLAIMS_PAGE, report_md

    report = json.loads((RESULTS / "report.json").read_text())
    md = (RESULTS / "report.md").read_text()
    assert md == report_md(report)
    for c in report["claims"]:
        if c["section"].startswith("3.3") and c["holds"] is False:
            start = md.index(f"### {c['id']}:")
            end = md.find("\n### ", start + 1)
            assert f"]({CLAIMS_PAGE})" in md[start:end], c["id"]
    assert (RESULTS / CLAIMS_PAGE).is_file()
    for section, page in _MODEL_PAGES.items():
        text = (ROOT / "docs" / "model" / f"{page}.md").read_text()
        assert re.search(
            rf"(?:^|\n)\(model-{re.escape(section)}\)=\n#+ {re.escape(section)} ", text
        ), (
            section,
            page,
        )
