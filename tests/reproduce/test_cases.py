"""The 3.3 case end to end on a tiny budget: every start run with and without its leaders."""

import csv
from dataclasses import replace

import numpy as np

from crestrl.config import load_config
from crestrl.kinds import LEADER
from crestrl.reproduce.cases import remove_leaders, rule_factory, run_episodes
from crestrl.reproduce.planning import BUDGETS, START_KINDS
from crestrl.reproduce.run import claims_33, fig6, rows_33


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
    ids = [c.id for c in claims]
    assert ids.count("3.3-lead") == 2 and ids.count("3.3-group") == 2
    lead = next(c for c in claims if c.id == "3.3-lead")
    assert lead.holds is not None  # 8 pairs: enough to decide
    assert set(lead.numbers["leader_front_index_by_kind"]) == set(START_KINDS)
    assert {c.train for c in claims} == {""}  # the agent-based model: no training seed
    assert (tmp_path / "fig6" / "fig6_metrics.png").stat().st_size > 1000
