"""The outputs of an unfinished map (``crestrl map --summarize``), on maps whose points are
written from rows made to decide each claim as wanted (``fake_map``, no simulation)."""

import csv
import json
import subprocess
import sys

from crestrl.cli import main
from crestrl.reproduce.mapping import (
    Point,
    finished_points,
    map_sensitivity,
    point_row,
    sensitivity_points,
    summarize_map,
)


def read_csv(path):
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


# ----------------------------------------------------------------------------- --summarize


def test_an_unfinished_map_is_summarized_saying_how_many_points(tmp_path, capsys, fake_map):
    src = tmp_path / "m"
    fake_map(src, total=64, done=set(range(20)))
    assert main(["map", "--summarize", "--out", str(src), "--quiet"]) == 0
    assert "summary of 20 of 64 points" in capsys.readouterr().out
    rows = read_csv(src / "map.csv")
    assert [int(r["point"]) for r in rows] == list(range(20))
    assert {r["3.3-lead"] for r in rows} == {"holds", "fails"}
    md = (src / "map.md").read_text()
    assert md.startswith("# Map: 20 of 64 points")
    assert "Unfinished: 20 of the map's 64 points are done" in md
    assert "## Verdicts (20 of 64 points)" in md
    lead = sum(r["3.3-lead"] == "holds" for r in rows)
    assert f"| 3.3-lead | {lead} | {20 - lead} | 0 | 0 |" in md
    sens = read_csv(src / "sensitivity.csv")
    assert sens and all(r["S1"] == "" for r in sens)  # 20 < 64: no indices ...
    assert {r["points"] for r in sens} == {"20"} and {r["total_points"] for r in sens} == {"64"}
    note = sens[0]["note"]  # ... and the reason
    assert "20 of 64 points done" in note and "partial sobol design" in note and "64" in note
    assert "ten harmonics" in note
    for c in ("3.3-lead", "3.3-group", "3.3-leaders-arrive", "3.3-all-arrive"):
        assert (src / "figures" / f"{c}.png").stat().st_size > 1000


def test_enough_finished_points_give_indices_that_find_the_influential_axis(tmp_path, fake_map):
    src = tmp_path / "m"
    fake_map(src, total=128, done=set(range(96)))
    n, total, _ = summarize_map(src)
    assert (n, total) == (96, 128)
    sens = [
        r for r in read_csv(src / "sensitivity.csv") if r["measure"] == "follower_distance_closed"
    ]
    assert [r["note"] for r in sens] == ["", "", ""]
    s1 = {r["param"]: float(r["S1"]) for r in sens}
    # the measure is 3 u0 plus a little: followers.w_local carries it
    assert s1["followers.w_local"] > 0.8 > max(s1["c3a.decay"], s1["c3a.boundary"])
    assert all(float(r["S1_conf"]) > 0 for r in sens)
    assert "# Map: 96 of 128 points" in (src / "map.md").read_text()


def test_a_finished_map_is_summarized_as_finished(tmp_path, fake_map):
    src = tmp_path / "m"
    fake_map(src, total=16)
    summarize_map(src)
    md = (src / "map.md").read_text()
    assert md.startswith("# Map: 16 of 16 points") and "Unfinished" not in md
    # a complete map has no partial-design note (RBD-FAST's own limit still applies)
    assert "partial" not in (src / "sensitivity.csv").read_text()


def test_a_saltelli_map_rests_on_complete_base_samples_only():
    def fake(i):
        return Point(f"p{i:04d}", i, (0.0, 0.0), (), (), "", 1, None, 1, "coarse")

    class Spec:
        design = "saltelli"
        axes = ("a", "b")  # groups of 4

    done = [fake(i) for i in (0, 1, 2, 3, 4, 5, 7, 8, 9, 10, 11)]
    assert [done[i].index for i in sensitivity_points(Spec(), done)] == [0, 1, 2, 3, 8, 9, 10, 11]


def test_the_summary_of_a_running_map_goes_elsewhere_and_leaves_it_untouched(
    tmp_path, capsys, fake_map
):
    src = tmp_path / "m"
    fake_map(src, total=16, done=set(range(5)))
    holder = subprocess.Popen(
        [
            sys.executable,
            "-c",
            "import sys, time\nfrom crestrl.io.lock import locked\n"
            "with locked(sys.argv[1], note='a running map'):\n"
            "    print('held', flush=True)\n    time.sleep(120)\n",
            str(src),
        ],
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        assert holder.stdout.readline().strip() == "held"
        before = sorted(p.relative_to(src) for p in src.rglob("*"))
        # into the map's own directory: refused in one line while the map runs there
        assert main(["map", "--summarize", "--out", str(src), "--quiet"]) == 2
        err = capsys.readouterr().err
        assert len(err.strip().splitlines()) == 1 and "a running map" in err
        # beside it: written, the map untouched
        out = tmp_path / "summary"
        args = ["map", "--summarize", "--from", str(src), "--out", str(out), "--quiet"]
        assert main(args) == 0
        assert sorted(p.relative_to(src) for p in src.rglob("*")) == before
    finally:
        holder.kill()
        holder.wait()
    assert (out / "map.md").read_text().startswith("# Map: 5 of 16 points")
    summary = json.loads((out / "summary.json").read_text())
    assert summary["points_done"] == 5 and summary["total_points"] == 16
    assert (out / "config.toml").read_text() == (src / "config.toml").read_text()
    assert main(args) == 0  # an earlier summary is replaced without --force


def test_a_summary_refuses_a_foreign_directory_and_bad_options(tmp_path, capsys, fake_map):
    src = tmp_path / "m"
    fake_map(src, total=16, done={0})
    empty = tmp_path / "empty"
    fake_map(empty, total=16, done=set())
    foreign = tmp_path / "mine"
    foreign.mkdir()
    (foreign / "notes.txt").write_text("keep")
    cases = [
        (["--from", str(src), "--out", str(foreign)], "pass --force"),
        (["--from", str(src), "--out", str(empty)], "holds a map"),
        (["--out", str(src), "--param", "followers.w_local=0:1"], "takes no --param"),
        (["--out", str(src), "--page", str(tmp_path / "p.md")], "not both"),
        (["--from", str(src)], "needs --out"),
    ]
    for extra, fragment in cases:
        assert main(["map", "--summarize", *extra, "--quiet"]) == 2
        err = capsys.readouterr().err
        assert len(err.strip().splitlines()) == 1 and fragment in err, (extra, err)
    assert (foreign / "notes.txt").read_text() == "keep"
    assert main(["map", "--summarize", "--out", str(empty), "--quiet"]) == 2
    assert "none of the map's 16 points is done" in capsys.readouterr().err


def test_map_sensitivity_leaves_out_a_measure_without_any_value(tmp_path, fake_map):
    src = tmp_path / "m"
    spec = fake_map(src, total=16, done={0, 1})
    points, infos = finished_points(src, spec)
    rows = [point_row(p, infos[p.name]) for p in points]
    measures = {r["measure"] for r in map_sensitivity(spec, points, rows)}
    assert measures == {"follower_distance_closed", "all_arrived"}
