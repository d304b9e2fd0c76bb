"""crestrl map end to end on tiny configs: every output, bad input refused in one line before
any work, a rerun skipping finished points, a row equal to a direct simulate, --confirm."""

import csv
import json
import sys

import pytest

from crestrl.cli import main
from crestrl.reproduce.mapping import CLAIMS, MEASURES

TINY_33 = ["leaders.count=2", "followers.count=3", "episode.max_steps=60", "c3a.scheme=coarse"]
PARAMS_33 = ["--param", "followers.w_local=0:1", "--param", "c3a.decay=0.01:1:log"]
# leaders that arrive within the cap, so that the measures are not all zero; the paper's
# fields, which simulate runs
TINY_32 = ["leaders.count=3", "episode.max_steps=250"]
PARAMS_32 = ["--param", "leaders.w_local=0.1:0.6", "--param", "leaders.count=2,3"]


def _sets(sets):
    return [a for s in sets for a in ("--set", s)]


def map_args(out, *extra, scenario="leaders_followers", sets=TINY_33, params=PARAMS_33):
    return [
        "map",
        scenario,
        *_sets(sets),
        *params,
        "--points",
        "4",
        "--starts",
        "2",
        "--jobs",
        "1",
        "--quiet",
        "--out",
        str(out),
        *extra,
    ]


def read_csv(path):
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


@pytest.fixture(scope="module")
def map33(tmp_path_factory):
    out = tmp_path_factory.mktemp("map") / "m33"
    assert main(map_args(out, "--confirm", "1")) == 0
    return out


@pytest.fixture(scope="module")
def map32(tmp_path_factory):
    out = tmp_path_factory.mktemp("map") / "m32"
    args = map_args(out, scenario="leaders_coa", sets=TINY_32, params=PARAMS_32)
    assert main(args) == 0
    return out


def test_a_tiny_map_writes_every_output(map33):
    for name in ("map.csv", "sensitivity.csv", "map.md", "map.json", "config.toml", "run.json"):
        assert (map33 / name).is_file(), name
    rows = read_csv(map33 / "map.csv")
    assert [r["point"] for r in rows] == ["0", "1", "2", "3"]
    assert {"followers.w_local", "c3a.decay", *MEASURES, *CLAIMS} <= set(rows[0])
    for c in ("3.3-lead", "3.3-group", "3.3-leaders-arrive", "3.3-all-arrive"):
        assert {r[c] for r in rows} == {"undecided"}  # 2 starts decide nothing
        assert (map33 / "figures" / f"{c}.png").stat().st_size > 1000
    assert {r["3.2-slower"] for r in rows} == {""}  # no CoA pair in a 3.3 config
    sens = read_csv(map33 / "sensitivity.csv")
    assert {r["param"] for r in sens} == {"followers.w_local", "c3a.decay"}
    run = json.loads((map33 / "run.json").read_text())
    assert run["seed"] == 0 and run["environment"]["cpu"]
    for p in (map33 / "points").iterdir():
        assert {"config.toml", "run.json", "episodes.csv", "point.json"} <= {
            f.name for f in p.iterdir()
        }
    text = (map33 / "map.md").read_text()
    assert "| 3.3-lead | 0 | 0 | 4 | 0 |" in text
    assert "RBD-FAST" in text


def test_rerunning_skips_the_finished_points(map33, capsys):
    (map33 / "points" / "p0002" / "point.json").unlink()
    before = read_csv(map33 / "map.csv")
    assert main(map_args(map33)) == 0
    assert "3 finished before (skipped), 1 to run" in capsys.readouterr().out
    assert main(["map", "--resume", "--out", str(map33), "--quiet", "--jobs", "1"]) == 0
    assert "4 finished before (skipped), 0 to run" in capsys.readouterr().out
    after = read_csv(map33 / "map.csv")
    drop = ("seconds", "node")
    assert [{k: v for k, v in r.items() if k not in drop} for r in after] == [
        {k: v for k, v in r.items() if k not in drop} for r in before
    ]


def test_a_point_record_that_is_a_link_is_refused_untouched(map33, tmp_path, capsys):
    record = map33 / "points" / "p0003" / "point.json"
    foreign = tmp_path / "foreign.json"
    foreign.write_text(record.read_text("utf-8"))
    record.unlink()
    record.symlink_to(foreign)
    before = foreign.read_bytes()
    try:
        code = main(map_args(map33))
        err = capsys.readouterr().err
        assert code == 2 and len(err.strip().splitlines()) == 1
        assert "is a symbolic link" in err and foreign.read_bytes() == before
    finally:
        record.unlink()
        record.write_bytes(before)


def test_another_map_into_the_same_directory_is_refused(map33, capsys):
    code = main(map_args(map33, "--starts", "3"))
    err = capsys.readouterr().err
    assert code == 2 and "holds another map" in err and "starts 2 there, 3 now" in err


def test_a_row_equals_a_direct_simulate_of_its_values(map32, tmp_path):
    rows = read_csv(map32 / "map.csv")
    assert any(float(r["arrived_fraction"]) > 0 for r in rows)
    row = rows[1]
    sets = [f"{k}={row[k]}" for k in ("leaders.w_local", "leaders.count")]
    out = tmp_path / "sim"
    args = ["simulate", str(map32 / "config.toml"), *_sets(sets), "--episodes", "2"]
    assert main([*args, "--quiet", "--out", str(out)]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert float(row["arrived_fraction"]) == summary["arrived_fraction"]
    assert float(row["mean_arrival_steps"]) == summary["mean_arrival_steps"]
    # the same with the scenario, the map's --set and the row's values
    out2 = tmp_path / "sim2"
    args = ["simulate", "leaders_coa", *_sets([*TINY_32, *sets]), "--episodes", "2"]
    assert main([*args, "--quiet", "--out", str(out2)]) == 0
    assert json.loads((out2 / "summary.json").read_text()) == summary


def test_a_3_2_map_decides_against_the_no_coa_pair(map32):
    rows = read_csv(map32 / "map.csv")
    assert {r["3.2-slower"] for r in rows} == {"undecided"}
    assert all(r["steps_to_90pct_cil"] for r in rows)
    assert {r["fields"] for r in rows} == {"paper"}


def test_confirm_reruns_points_on_the_paper_fields(map33, tmp_path):
    assert {r["fields"] for r in read_csv(map33 / "map.csv")} == {"coarse"}
    (row,) = read_csv(map33 / "confirm.csv")
    assert (row["point"], row["fields"]) == ("1", "paper")
    assert "## Confirmed on the paper's fields" in (map33 / "map.md").read_text()
    sets = [f"{k}={row[k]}" for k in ("followers.w_local", "c3a.decay")]
    out = tmp_path / "sim"
    args = ["simulate", str(map33 / "config.toml"), *_sets(sets), "--episodes", "2"]
    assert main([*args, "--quiet", "--out", str(out)]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert float(row["arrived_fraction"]) == summary["arrived_fraction"]


@pytest.mark.parametrize(
    ("params", "fragment"),
    [
        (["--param", "followers.w_local=1:0"], "LO 1 must be below HI 0"),
        (["--param", "c3a.decay=0:1:log"], "log axis needs LO > 0"),
        (["--param", "followers.speed=0:1"], "no such config key"),
        (["--param", "c3a.scheme=0:1"], "is not a number"),
        (["--param", "followers.w_local=0:1", "--points", "16384"], "more than 10000"),
        (["--param", "followers.w_local=0:1", "--points", "6"], "power of two"),
        ([], "at least one --param"),
        (["--param", "c3a.window_half_width=1:4"], "map point"),
    ],
)
def test_bad_params_are_refused_in_one_line_before_anything(tmp_path, capsys, params, fragment):
    out = tmp_path / "m"
    args = ["map", "leaders_followers", *_sets(TINY_33), *params, "--out", str(out)]
    assert main(args) == 2
    err = capsys.readouterr().err
    assert fragment in err and err.count("\n") == 1 and "Traceback" not in err
    assert not out.exists()


def test_a_map_over_an_axis_its_scenario_ignores_is_refused(tmp_path, capsys):
    """leaders_coa's cells start uniformly: a map of start.region_height would vary nothing."""
    out = tmp_path / "m"
    args = ["map", "leaders_coa", "--param", "start.region_height=2:6", "--out", str(out)]
    assert main([*args, "--points", "4", "--starts", "2"]) == 2
    err = capsys.readouterr().err
    assert "acts only with start.layout = 'region'" in err and err.count("\n") == 1
    assert not out.exists()


def test_without_salib_the_command_says_how_to_install_it(tmp_path, capsys, monkeypatch):
    monkeypatch.setitem(sys.modules, "SALib", None)
    assert main(map_args(tmp_path / "m")) == 2
    err = capsys.readouterr().err
    assert "pip install 'crestrl[map]'" in err and err.count("\n") == 1
    assert not (tmp_path / "m").exists()


def test_confirm_out_of_range_is_refused(tmp_path, capsys):
    assert main(map_args(tmp_path / "m", "--confirm", "9")) == 2
    assert "the map's points are 0..3" in capsys.readouterr().err


@pytest.mark.ray
def test_ray_gives_the_same_rows_and_resumes(map33, tmp_path, ray_procs, capsys):
    import shutil

    out = tmp_path / "ray"
    shutil.copytree(map33, out)
    (out / "points" / "p0001" / "point.json").unlink()
    args = [a for a in map_args(out, "--executor", "ray") if a not in ("--jobs", "1")]
    args += ["--confirm", "1"]
    assert main(args) == 0
    assert "4 finished before (skipped), 1 to run" in capsys.readouterr().out
    drop = ("seconds", "node")
    ours = [{k: v for k, v in r.items() if k not in drop} for r in read_csv(out / "map.csv")]
    theirs = [{k: v for k, v in r.items() if k not in drop} for r in read_csv(map33 / "map.csv")]
    assert ours == theirs


def test_a_point_that_cannot_place_its_cells_is_recorded_and_the_map_goes_on(tmp_path, capsys):
    """Too many followers for the start region at one end of the range: that point is kept as
    infeasible with its reason, no claim decided, and every other point still runs."""
    out = tmp_path / "crowded"
    sets = [*TINY_33, "start.region_height=2", "start.max_tries=2000"]
    params = ["--param", "followers.per_leader=0.5:30"]
    assert main(map_args(out, sets=sets, params=params)) == 0
    rows = read_csv(out / "map.csv")
    crowded = [r for r in rows if r["infeasible"]]
    fine = [r for r in rows if not r["infeasible"]]
    assert crowded and fine, rows
    for r in crowded:
        assert "could not place" in r["infeasible"]
        assert all(r[c] == "" for c in CLAIMS) and all(r[m] == "" for m in MEASURES)
    for r in fine:
        assert r["3.3-lead"] == "undecided" and r["follower_arrived_fraction"] != ""
    assert "could not be set up" in (out / "map.md").read_text()
    info = json.loads(
        (out / "points" / f"p{int(crowded[0]['point']):04d}" / "point.json").read_text()
    )
    assert "could not place" in info["infeasible"]
