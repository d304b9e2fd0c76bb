"""The 3.3 case end to end on a tiny budget: every start run with and without its leaders."""

import csv
from dataclasses import replace

import numpy as np

from crestrl.config import load_config
from crestrl.kinds import LEADER
from crestrl.reproduce.cases import arrival_heights, remove_leaders, rule_factory, run_episodes
from crestrl.reproduce.mapping import MEASURES
from crestrl.reproduce.parts import rows_33
from crestrl.reproduce.planning import BUDGETS, START_KINDS
from crestrl.reproduce.run import claims_33, fig6


def test_the_same_start_without_leaders_keeps_every_follower_where_it_was():
    cfg = load_config("leaders_followers", ["episode.max_steps=5"])
    kept = run_episodes(cfg, rule_factory, 2, 11, "kept")
    gone = run_episodes(cfg, rule_factory, 2, 11, "removed", edit_start=remove_leaders)
    leaders = cfg.leaders.count
    for a, b in zip(kept.episodes, gone.episodes, strict=True):
        ta, tb = a.trajectory, b.trajectory
        assert ta is not None and tb is not None
        assert np.all(tb.kinds[:leaders] == LEADER)
        # frame 0: the same positions; the leaders of the control never move
        assert np.array_equal(ta.positions[0], tb.positions[0])
        assert np.array_equal(tb.positions[-1, :leaders], tb.positions[0, :leaders])
        assert not np.array_equal(ta.positions[-1, :leaders], ta.positions[0, :leaders])


def test_fig6_writes_the_leaderless_control_and_decides_every_claim(tmp_path):
    budget = replace(BUDGETS["quick"], episodes_33_per_kind=2, max_steps_33=40)
    rows, removed, results, configs = rows_33(None, "", budget, 5)
    fig6(rows, removed, results, configs, tmp_path)
    claims = claims_33(rows, removed, budget)
    with (tmp_path / "fig6" / "leaders_removed.csv").open() as f:
        removed = list(csv.DictReader(f))
    with (tmp_path / "fig6" / "episodes.csv").open() as f:
        kept = list(csv.DictReader(f))
    assert len(removed) == len(kept) == 2 * len(START_KINDS) * 2  # rules x kinds x episodes
    for row in (*removed, *kept):
        assert float(row["follower_arrived_fraction"]) >= 0.0
        assert row["follower_distance_closed"] != ""
    assert all(r["nc_clusters_at_100"] != "" for r in kept)
    # the heights at which cells were counted arrived, under the names crestrl map reads
    assert {"arrival_height", "lowest_arrival_height"} <= set(kept[0])
    assert "arrival_height" in MEASURES
    ids = [c.id for c in claims]
    assert ids.count("3.3-lead") == 2 and ids.count("3.3-group") == 2
    lead = next(c for c in claims if c.id == "3.3-lead")
    assert lead.holds is not None  # 8 pairs: enough to decide
    assert set(lead.numbers["leader_front_index_by_kind"]) == set(START_KINDS)
    assert {c.train for c in claims} == {""}  # the agent-based model: no training seed
    assert (tmp_path / "fig6" / "fig6_metrics.png").stat().st_size > 1000


def test_the_causal_control_stops_at_its_horizon_and_both_sides_are_measured_there():
    budget = replace(BUDGETS["quick"], episodes_33_per_kind=1, max_steps_33=30, control_steps_33=12)
    rows, removed, results, _ = rows_33(None, "", budget, 5)
    assert {r["steps"] for r in removed} <= set(range(13))
    assert max(r["steps"] for r in removed) == 12
    assert max(r["steps"] for r in rows) == 30  # the episodes with leaders run on
    assert {r["progress_step"] for r in (*rows, *removed)} == {12}
    # with leaders, the progress at step 12 is that of frame 12 of the kept trajectory
    cfg = load_config("leaders_followers", ["episode.max_steps=30"])
    traj = results["paper/mixed/rule"].episodes[0].trajectory
    assert traj is not None
    from crestrl.kinds import FOLLOWER, PLACODE
    from crestrl.metrics import cell_progress

    kinds = traj.kinds[traj.kinds != PLACODE]
    at12 = cell_progress(traj, reference="row")[12][kinds == FOLLOWER].mean()
    row = next(r for r in rows if (r["rule"], r["kind"]) == ("paper", "mixed"))
    assert row["follower_distance_closed"] == float(at12)
    assert cfg.followers.count == int((kinds == FOLLOWER).sum())
    claims = claims_33(rows, removed, budget)
    lead = next(c for c in claims if c.id == "3.3-lead")
    assert "by step 12" in lead.test


def test_follower_progress_counts_only_arrivals_by_its_frame():
    cfg = load_config("leaders_followers", ["episode.max_steps=10"])
    res = run_episodes(cfg, rule_factory, 1, 3, "p")
    traj = res.episodes[0].trajectory
    assert traj is not None
    from crestrl.kinds import FOLLOWER, PLACODE
    from crestrl.reproduce.cases import follower_progress

    kinds = traj.kinds[traj.kinds != PLACODE]
    arrival = np.full(kinds.size, -1)
    followers = np.flatnonzero(kinds == FOLLOWER)
    arrival[followers[:3]] = 5  # three followers "arrived" at step 5
    early = follower_progress(traj, arrival, cfg, at=4)
    late = follower_progress(traj, arrival, cfg, at=5)
    end = follower_progress(traj, arrival, cfg)
    assert early["follower_arrived_fraction"] == 0.0
    three = 3 / followers.size
    assert late["follower_arrived_fraction"] == end["follower_arrived_fraction"] == three
    assert (early["progress_step"], end["progress_step"]) == (4, 10)
    assert follower_progress(traj, arrival, cfg, at=99)["progress_step"] == 10


def test_arrival_heights_are_the_mean_and_the_lowest_of_the_arrived_cells():
    assert arrival_heights([9.5, None, 8.5, 9.0]) == {
        "arrival_height": 9.0,
        "lowest_arrival_height": 8.5,
    }
    assert arrival_heights([None, None]) == {"arrival_height": None, "lowest_arrival_height": None}
