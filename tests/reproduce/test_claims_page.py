"""The page on where the claims hold (``crestrl map --page``): each claim's share of the
mapped space, the closest point and its shortfalls, on maps written from rows made to decide
each claim as wanted (``fake_map``), and the kept page against the kept map."""

import dataclasses
import math
from pathlib import Path

import pytest

from crestrl.cli import main
from crestrl.reproduce import claims as cl
from crestrl.reproduce import claims_page as cp
from crestrl.reproduce.mapping import CLAIMS
from crestrl.reproduce.report import read_rows, write_rows

ROOT = Path(__file__).resolve().parents[2]
RESULTS = ROOT / "docs" / "results"
KEPT_MAP = RESULTS / "map" / "leaders_followers"
KEPT_PAGE = RESULTS / "where_claims_hold.md"


# ----------------------------------------------------------------------------- shortfalls


def _verdict(claim, holds, **numbers):
    return cl.Verdict(claim, holds, numbers, "", "")


def test_a_shortfall_is_zero_when_a_claim_holds_and_grows_with_the_distance():
    assert cp.shortfall(_verdict("3.3-group", True)) == 0.0
    assert cp.shortfall(_verdict("3.3-group", None)) is None
    group = _verdict("3.3-group", False, nc_clusters_at_100=6.0, nc_clusters_at_500=3.0)
    assert cp.shortfall(group) == pytest.approx(0.5)  # 6 clusters against at most 4
    leaders = _verdict("3.3-leaders-arrive", False, fraction=0.475)
    assert cp.shortfall(leaders) == pytest.approx(0.5)
    lead = _verdict(
        "3.3-lead", False, distance_closed_wilcoxon_p=0.001, arrived_fraction_wilcoxon_p=0.1
    )
    assert cp.shortfall(lead) == pytest.approx(0.5)  # one decade above 0.01 of two
    none = _verdict(
        "3.3-lead", False, distance_closed_wilcoxon_p=0.001, arrived_fraction_wilcoxon_p=None
    )
    assert cp.shortfall(none) == 1.0  # no test possible: no effect at all
    spread = _verdict("3.3-all-arrive", False, fraction=0.95, spread=0.2)
    assert cp.shortfall(spread) == pytest.approx(1.0)


# ----------------------------------------------------------------------------- the page


def _table(text):
    rows = {}
    for line in text.splitlines():
        for c in CLAIMS:
            if line.startswith(f"| {cl.STATEMENTS[c][1]} |"):
                rows[c] = line
    return rows


def test_the_page_gives_each_claims_share_and_the_point_where_all_hold(tmp_path, capsys, fake_map):
    src = tmp_path / "lf"
    fake_map(src, total=32, done=set(range(24)), every_at=8)
    page = tmp_path / "docs" / "where.md"
    assert main(["map", "--page", str(page), "--from", str(src), "--quiet"]) == 0
    assert "4 figures" in capsys.readouterr().out
    text = page.read_text()
    assert text.splitlines()[0] == cp.PAGE_MARK
    table = _table(text)
    assert len(table) == 7  # one table: every claim of 3.2 and 3.3
    for c in CLAIMS[:3]:
        assert "not mapped yet" in table[c]
    # lead at 0, 4, ..., 20 of 0..23; group at the even ones; leaders but at multiples of 3
    assert "**25 %**: 6 of 24 points" in table["3.3-lead"]
    assert "**50 %**: 12 of 24 points" in table["3.3-group"]
    assert "**67 %**: 16 of 24 points" in table["3.3-leaders-arrive"]
    assert "**4 %**: 1 of 24 points" in table["3.3-all-arrive"]
    assert "24 of 32 points done" in table["3.3-lead"]
    assert "none yet: 24 of 32 points done, fewer than 64" in table["3.3-lead"]
    assert "`followers.w_local`" in table["3.3-lead"]  # the Spearman hint
    assert "**every 3.3 claim holds at 1 of 24 points** (p0008)" in text
    assert "unfinished: 24 of 32 points done" in text
    for c in CLAIMS[3:]:
        assert (tmp_path / "docs" / "where" / f"lf-{c}.png").stat().st_size > 1000
        assert f"](where/lf-{c}.png)" in table[c]


def test_without_such_a_point_the_page_names_the_closest_with_its_numbers(tmp_path, fake_map):
    src = tmp_path / "lf"
    fake_map(src, total=32, done=set(range(24)))
    page = tmp_path / "where.md"
    cp.write_page(page, [src])
    text = page.read_text()
    assert "no point holds every 3.3 claim" in text
    # 3 of 4 hold at 4, 8, 16 and 20; at 16 all cells arrive in 7 of 8 starts: the closest
    assert "The closest is point 16 (`p0016`), where 3 of its 4 claims hold" in text
    assert "(summed shortfall 0.03)" in text
    assert "| 3.3-all-arrive | fails: 0.88 of episodes (config 0.88) | 0.03 |" in text
    assert "Claims holding per point: 3 of 4 at 4, 2 of 4 at 6, 1 of 4 at 10, 0 of 4 at 4" in text


def test_the_page_redecides_the_claims_as_the_points_recorded_them(tmp_path, fake_map):
    src = tmp_path / "lf"
    fake_map(src, total=16, done={1, 4, 8})
    view = cp.load_map(src)
    for p in view.points:
        again = cp.redecide(view, p)
        recorded = view.infos[p.name]["verdicts"]
        assert {c: v.holds for c, v in again.items()} == {
            c: v["holds"] for c, v in recorded.items()
        }
        assert {c: v.summary for c, v in again.items()} == {
            c: v["summary"] for c, v in recorded.items()
        }


def test_the_page_replaces_only_a_page_it_wrote(tmp_path, capsys, fake_map):
    src = tmp_path / "lf"
    fake_map(src, total=16, done={0})
    page = tmp_path / "page.md"
    page.write_text("# someone's notes\n")
    assert main(["map", "--page", str(page), "--from", str(src), "--quiet"]) == 2
    assert "not written by crestrl map --page" in capsys.readouterr().err
    assert page.read_text() == "# someone's notes\n"
    assert main(["map", "--page", str(page), "--from", str(src), "--force", "--quiet"]) == 0
    assert main(["map", "--page", str(page), "--from", str(src), "--quiet"]) == 0
    assert main(["map", "--page", str(page), "--quiet"]) == 2
    assert "--from MAP" in capsys.readouterr().err


def test_the_kept_page_is_the_one_the_kept_map_gives():
    """The page cannot drift: written again from every map in docs/results/map it is the kept
    one (after more points of a kept map are kept, run `crestrl map --page` again)."""
    maps = sorted(p for p in KEPT_MAP.parent.iterdir() if (p / "map.json").is_file())
    assert [m.name for m in maps] == ["leaders_coa", "leaders_followers"]
    views = [cp.load_map(m) for m in maps]
    folder = KEPT_PAGE.with_suffix("")
    text = cp.page_text(views, folder.name, folder / cp.ARRIVAL_FILE)
    assert text == KEPT_PAGE.read_text()
    for c in CLAIMS[:3]:
        assert (folder / f"leaders_coa-{c}.png").is_file()
    for c in CLAIMS[3:]:
        assert (folder / f"leaders_followers-{c}.png").is_file()


def test_the_kept_map_says_how_many_of_its_points_the_page_rests_on():
    view = cp.load_map(KEPT_MAP)
    text = KEPT_PAGE.read_text()
    assert f"{len(view.points)} of {view.spec.total} points done" in text
    assert all(math.isfinite(r["seconds"]) for r in view.rows)


# ----------------------------------------------------------------------------- rows


def test_rows_read_back_as_written(tmp_path):
    rows = [{"a": 1, "b": 2.5, "c": True, "d": None, "e": "x"}, {"a": 2, "f": False}]
    write_rows(tmp_path / "r.csv", rows)
    back = read_rows(tmp_path / "r.csv")
    assert back == [
        {"a": 1, "b": 2.5, "c": True, "d": None, "e": "x", "f": None},
        {"a": 2, "b": None, "c": None, "d": None, "e": None, "f": False},
    ]


def test_a_finished_map_with_such_a_point_asks_for_confirmation_first(tmp_path, fake_map):
    src = tmp_path / "lf"
    fake_map(src, total=16, every_at=8)
    page = tmp_path / "where.md"
    cp.write_page(page, [src])
    text = page.read_text()
    assert "all 16 points done" in text and "unfinished" not in text
    assert "**every 3.3 claim holds at 1 of 16 points** (p0008)" in text
    assert "it must be confirmed on the paper's fields" in text


def test_from_without_summarize_or_page_is_refused_in_one_line(tmp_path, capsys, fake_map):
    src = tmp_path / "lf"
    fake_map(src, total=16, done={0})
    assert main(["map", "--from", str(src), "--out", str(tmp_path / "x"), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "goes with --summarize or --page" in err
    assert main(["map", "leaders_coa", "--param", "c3a.decay=0.01:1", "--quiet"]) == 2
    assert "map needs --out DIR" in capsys.readouterr().err


def test_early_grouping_is_mapped_over_its_thresholds(tmp_path, fake_map):
    """The table of early grouping under other thresholds: the claim's own cell is the share
    of the main table, and a looser threshold never holds at fewer points."""
    src = tmp_path / "lf"
    fake_map(src, total=32, done=set(range(24)), every_at=8)
    view = cp.load_map(src)
    shares = cp.grouping_shares(view)
    own = shares[(cl.GROUP_MAX_AT_100, cl.GROUP_MAX_AT_500)]
    assert own == (12, 24)  # group holds at the even points, as the main table says
    # the odd points have 6 clusters at step 100 and 5 at 500: they group under 6 and 6 only
    assert shares[(2.0, 2.0)] == (12, 24) and shares[(6.0, 6.0)] == (24, 24)
    assert shares[(8.0, 4.0)] == (12, 24)
    for (a, b), (k, n) in shares.items():
        assert n == 24
        for (a2, b2), (k2, _) in shares.items():
            if a2 >= a and b2 >= b:
                assert k2 >= k, ((a, b), (a2, b2))
    page = tmp_path / "where.md"
    cp.write_page(page, [src])
    text = page.read_text()
    assert "### Early grouping under other thresholds (`lf`)" in text
    assert "| 4 | " in text and "**50 % (12 of 24)**" in text


def test_points_confirmed_on_the_paper_fields_are_compared_with_their_rows(tmp_path, fake_map):
    """The decision says how many verdicts of the rerun points stayed, names those that
    flipped, and how many of the holding points still hold on the paper's fields."""
    src = tmp_path / "lf"
    fake_map(src, total=16, every_at=8)
    view = cp.load_map(src)
    rows = {int(r["point"]): r for r in view.rows}
    assert "Not yet confirmed on the paper's fields" in "\n".join(cp._decision([view]))
    flipped = {**rows[8], "3.3-all-arrive": "fails"}
    text = "\n".join(
        cp._decision([dataclasses.replace(view, confirmed=2, confirmed_rows=(rows[3], flipped))])
    )
    assert "2 points rerun (`crestrl map --confirm`); 7 of 8 of their verdicts are the same" in text
    assert "(p0008 3.3-all-arrive holds -> fails)" in text
    assert "Of the 1 of these points confirmed, every claim still holds at 0" in text
    assert "The closest point on the paper's fields" not in text


def test_no_scenario_is_shipped_when_one_study_holds_nowhere(tmp_path, fake_map):
    held, never = tmp_path / "a", tmp_path / "b"
    fake_map(held, total=16, every_at=8)
    fake_map(never, total=16)
    text = "\n".join(cp._decision([cp.load_map(never)]))
    assert "**No scenario is shipped**: no point of the 3.3 map holds every 3.3 claim" in text
    assert "it must be confirmed" not in text and "The closest is point" in text
    assert "it must be confirmed" in "\n".join(cp._decision([cp.load_map(held)]))
