"""Every claim decided from hand-made rows: it holds, it fails when the effect is reversed or
absent, and it is undecided (None) on too little data."""

import numpy as np
import pytest

from crestrl.reproduce import claims as cl

N = 20  # episodes per hand-made case, comfortably above MIN_SAMPLES
FEW = cl.MIN_SAMPLES - 1
KINDS = ("mixed", "leaders_front", "leaders_behind", "spread")


def spread_values(centre, n=N, width=1.0):
    """n distinct values spaced evenly around centre (no ties)."""
    return list(centre + width * (np.arange(n) - (n - 1) / 2) / n)


# ---------------------------------------------------------------------------- 3.1 directions


def points(errors):
    return [{"point": i, "error_deg": e} for i, e in enumerate(errors)]


def test_directions_hold_when_the_errors_are_small():
    v = cl.directions(points(spread_values(2.0, 400, 2.0)))
    assert v.holds is True and v.claim == "3.1-directions"
    lo, hi = v.numbers["ci95"]
    assert lo < v.numbers["direction_error_deg"] < hi < cl.DIRECTION_LIMIT_DEG


def test_directions_fail_when_the_errors_are_large_or_the_interval_reaches_the_limit():
    assert cl.directions(points(spread_values(40.0, 400, 10.0))).holds is False
    # mean below the limit, but so few and so scattered points that the CI crosses it
    assert cl.directions(points([0.5, 9.0, 0.5, 9.0, 0.5, 9.0, 0.5, 9.0])).holds is False


def test_directions_undecided_on_too_few_points():
    v = cl.directions(points([1.0] * FEW))
    assert v.holds is None and v.numbers == {"n": FEW}


# ---------------------------------------------------------------------------- 3.1 arrival


def starts(learned, rule):
    return [
        {"episode": k, "learned": a, "rule": b}
        for k, (a, b) in enumerate(zip(learned, rule, strict=True))
    ]


def test_arrival_paper_holds_for_the_same_distribution():
    rule = spread_values(160.0, N, 20.0)
    v = cl.arrival_paper(starts(rule[::-1], rule))
    assert v.holds is True
    assert v.numbers["mannwhitney_p"] > 0.9 and abs(v.numbers["relative_difference"]) < 1e-12


def test_arrival_paper_fails_when_learned_is_slower_or_does_not_arrive():
    rule = spread_values(160.0, N, 20.0)
    slower = cl.arrival_paper(starts([r * 1.3 for r in rule], rule))
    assert slower.holds is False and slower.numbers["mannwhitney_p"] < 0.05
    # same steps where it arrives, but one episode in ten never does
    missing = [None if k % 10 == 0 else r for k, r in enumerate(rule[::-1])]
    v = cl.arrival_paper(starts(missing, rule))
    assert v.holds is False and v.numbers["arrived_fraction"] == pytest.approx(0.9)


def test_arrival_paper_fails_on_a_small_but_significant_shift():
    # 2.5 % slower everywhere, many starts: the means are within 3 % but Mann-Whitney rejects
    rule = spread_values(160.0, 400, 4.0)
    v = cl.arrival_paper(starts([r * 1.025 for r in rule], rule))
    assert v.holds is False and v.numbers["mannwhitney_p"] < 0.05


def test_arrival_paper_undecided_on_too_few_arrivals():
    rule = spread_values(160.0, N, 20.0)
    learned = [r if k < FEW else None for k, r in enumerate(rule)]
    assert cl.arrival_paper(starts(learned, rule)).holds is None
    assert cl.arrival_paper(starts(rule, [None] * N)).holds is None


def test_arrival_paired_holds_for_differences_well_inside_the_margin():
    rule = spread_values(160.0, N, 20.0)
    learned = [r + (0.1 if k % 2 else -0.1) for k, r in enumerate(rule)]  # +-0.1, margin 1.6
    v = cl.arrival_equivalent(starts(learned, rule))
    assert v.holds is True and v.numbers["tost_p"] < 0.05
    assert v.numbers["learned_slower"] == N // 2 and v.numbers["learned_faster"] == N // 2
    assert v.numbers["margin"] == pytest.approx(1.6)
    lo, hi = v.numbers["ci95"]
    assert lo < 0.0 < hi


def test_arrival_paired_fails_when_learned_is_slower_by_more_than_the_margin():
    rule = spread_values(160.0, N, 20.0)
    learned = [r + 3.0 + (0.1 if k % 2 else -0.1) for k, r in enumerate(rule)]
    v = cl.arrival_equivalent(starts(learned, rule))
    assert v.holds is False and v.numbers["learned_slower"] == N
    faster = [r - 3.0 + (0.1 if k % 2 else -0.1) for k, r in enumerate(rule)]
    w = cl.arrival_equivalent(starts(faster, rule))
    assert w.holds is False and w.numbers["learned_faster"] == N


def test_arrival_paired_fails_when_too_few_learned_episodes_arrive():
    rule = spread_values(160.0, N, 20.0)
    learned = [None if k % 10 == 0 else r for k, r in enumerate(rule)]
    v = cl.arrival_equivalent(starts(learned, rule))
    assert v.holds is False and v.numbers["tost_p"] < 0.05


def test_arrival_paired_undecided_on_too_few_pairs():
    rule = spread_values(160.0, N, 20.0)
    learned = [r if k < FEW else None for k, r in enumerate(rule)]
    assert cl.arrival_equivalent(starts(learned, rule)).holds is None


# ---------------------------------------------------------------------------- 3.2


def rows32(steps=None, nn=None, n=N):
    steps = steps if steps is not None else spread_values(230.0, n, 40.0)
    nn = nn if nn is not None else spread_values(1.0, n, 0.2)
    return [
        {"episode": k, "steps_to_90pct": s, "nearest_neighbour_distance": d, "clusters": 3.0}
        for k, (s, d) in enumerate(zip(steps, nn, strict=True))
    ]


def test_slower_with_coa_holds_when_coa_is_slower_in_every_pair():
    cil = rows32()
    coa = rows32(steps=[r["steps_to_90pct"] * 1.1 for r in cil])
    v = cl.slower_with_coa(cil, coa, 1500)
    assert v.holds is True and v.numbers["wilcoxon_p"] < 0.01
    assert v.numbers["median_ratio"] == pytest.approx(1.1)


def test_slower_with_coa_counts_episodes_that_never_arrive_as_the_cap():
    cil = rows32()
    coa = rows32(steps=[None] * N)
    v = cl.slower_with_coa(cil, coa, 1500)
    assert v.holds is True and v.numbers["never_reached_90pct_coa"] == N
    assert v.numbers["median_steps_to_90pct_coa"] == 1501.0


def test_slower_with_coa_fails_when_reversed_or_absent():
    cil = rows32()
    faster = rows32(steps=[r["steps_to_90pct"] * 0.9 for r in cil])
    assert cl.slower_with_coa(cil, faster, 1500).holds is False
    assert cl.slower_with_coa(cil, rows32(), 1500).holds is False  # identical: no effect
    # significant but tiny (1 % slower): below the 1.02 ratio
    tiny = rows32(steps=[r["steps_to_90pct"] * 1.01 for r in cil])
    v = cl.slower_with_coa(cil, tiny, 1500)
    assert v.holds is False and v.numbers["wilcoxon_p"] < 0.01


def test_slower_with_coa_pairs_by_episode_not_by_order():
    cil = rows32()
    coa = rows32(steps=[r["steps_to_90pct"] * 1.1 for r in cil])
    assert cl.slower_with_coa(cil, coa[::-1], 1500).holds is True


def test_slower_with_coa_undecided_on_too_few_pairs():
    cil = rows32(n=FEW)
    coa = rows32(steps=[r["steps_to_90pct"] * 2 for r in cil], n=FEW)
    assert cl.slower_with_coa(cil, coa, 1500).holds is None


def test_cluster_with_coa_holds_when_coa_packs_the_leaders_closer():
    cil = rows32()
    coa = rows32(nn=[r["nearest_neighbour_distance"] * 0.8 for r in cil])
    v = cl.cluster_with_coa(cil, coa)
    assert v.holds is True and v.numbers["relative_drop"] == pytest.approx(0.2)


def test_cluster_with_coa_fails_when_reversed_absent_or_too_small():
    cil = rows32()
    wider = rows32(nn=[r["nearest_neighbour_distance"] * 1.2 for r in cil])
    assert cl.cluster_with_coa(cil, wider).holds is False
    assert cl.cluster_with_coa(cil, rows32()).holds is False
    small = rows32(nn=[r["nearest_neighbour_distance"] * 0.95 for r in cil])
    v = cl.cluster_with_coa(cil, small)
    assert v.holds is False and v.numbers["wilcoxon_p"] < 0.01


def test_cluster_with_coa_undecided_on_too_few_pairs():
    cil = rows32(n=FEW)
    coa = rows32(nn=[r["nearest_neighbour_distance"] * 0.5 for r in cil], n=FEW)
    assert cl.cluster_with_coa(cil, coa).holds is None


def test_arrive_32_holds_when_every_episode_gets_there_in_time():
    v = cl.arrive_32(rows32(), rows32())
    assert v.holds is True and v.numbers["episodes_not_reaching_90pct"] == 0


def test_arrive_32_fails_when_one_episode_never_arrives_or_arrives_late():
    late = rows32(steps=[*spread_values(230.0, N - 1, 40.0), 1600.0])
    assert cl.arrive_32(rows32(), late).holds is False
    never = rows32(steps=[*spread_values(230.0, N - 1, 40.0), None])
    v = cl.arrive_32(never, rows32())
    assert v.holds is False and v.numbers["episodes_not_reaching_90pct"] == 1


def test_arrive_32_undecided_on_too_few_episodes():
    assert cl.arrive_32(rows32(n=FEW // 2), rows32(n=FEW - FEW // 2)).holds is None


# ---------------------------------------------------------------------------- 3.3


def rows33(closed, arrived, **extra):
    """Rows over the four kinds of start; ``closed``/``arrived`` per row in order."""
    out = []
    for i, (c, a) in enumerate(zip(closed, arrived, strict=True)):
        row = {
            "kind": KINDS[i % 4],
            "episode": i // 4,
            "follower_distance_closed": c,
            "follower_arrived_fraction": a,
            "leader_front_index": 1.0,
        }
        row.update({k: v[i] for k, v in extra.items()})
        out.append(row)
    return out


def test_leaders_guide_holds_when_followers_get_further_with_leaders():
    base = spread_values(1.0, N, 0.5)
    without = rows33(base, [0.0] * N)
    with_ = rows33([b + 2.0 for b in base], spread_values(0.6, N, 0.4))
    v = cl.leaders_guide(with_, without)
    assert v.holds is True
    assert v.numbers["distance_closed_rank_biserial"] == 1.0
    assert v.numbers["arrived_fraction_wilcoxon_p"] < 0.01
    assert v.numbers["leader_front_index_by_kind"] == dict.fromkeys(KINDS, 1.0)


def test_leaders_guide_fails_when_leaders_hold_followers_back_or_change_nothing():
    base = spread_values(1.0, N, 0.5)
    with_ = rows33(base, [0.0] * N)
    without = rows33([b + 2.0 for b in base], spread_values(0.6, N, 0.4))
    assert cl.leaders_guide(with_, without).holds is False  # reversed
    assert cl.leaders_guide(with_, with_).holds is False  # absent
    # distance closed larger with leaders, yet no follower arrives either way
    closer = rows33([b + 2.0 for b in base], [0.0] * N)
    v = cl.leaders_guide(closer, with_)
    assert v.holds is False and v.numbers["distance_closed_wilcoxon_p"] < 0.01
    # followers arrive more with leaders but close less distance
    v = cl.leaders_guide(rows33(base, [0.5] * N), rows33([b + 1 for b in base], [0.0] * N))
    assert v.holds is False and v.numbers["arrived_fraction_wilcoxon_p"] < 0.01


def test_leaders_guide_pairs_the_same_starts():
    base = spread_values(1.0, N, 0.5)
    without = rows33(base, [0.0] * N)
    with_ = rows33([b + 2.0 for b in base], spread_values(0.6, N, 0.4))
    assert cl.leaders_guide(with_[::-1], without).holds is True
    # rows of other starts do not pair
    other = [{**r, "episode": r["episode"] + 100} for r in without]
    assert cl.leaders_guide(with_, other).holds is None


def test_leaders_guide_undecided_on_too_few_pairs():
    base = spread_values(1.0, FEW, 0.5)
    v = cl.leaders_guide(rows33([b + 5 for b in base], [1.0] * FEW), rows33(base, [0.0] * FEW))
    assert v.holds is None


def grouped(c100, c500, n=N):
    return rows33([0.0] * n, [0.0] * n, nc_clusters_at_100=c100, nc_clusters_at_500=c500)


def test_group_early_holds_for_few_clusters_of_all_cells():
    v = cl.group_early(grouped([3] * N, [2] * N), 1.1)
    assert v.holds is True and v.numbers["nc_clusters_at_500"] == 2.0


def test_group_early_fails_for_many_clusters_early_or_late():
    assert cl.group_early(grouped([8] * N, [2] * N), 1.1).holds is False
    assert cl.group_early(grouped([3] * N, [6] * N), 1.1).holds is False


def test_group_early_counts_all_nc_cells_not_followers_only():
    rows = grouped([8] * N, [6] * N)
    for r in rows:
        r["follower_clusters_at_100"] = r["follower_clusters_at_500"] = 1
    assert cl.group_early(rows, 1.1).holds is False


def test_group_early_undecided_on_too_few_episodes():
    assert cl.group_early(grouped([1] * FEW, [1] * FEW, FEW), 1.1).holds is None


def flags(key, values):
    return rows33([0.0] * len(values), [0.0] * len(values), **{key: values})


def test_leaders_arrive_holds_fails_and_is_undecided():
    assert cl.leaders_arrive(flags("leaders_all_arrived", [True] * N), 6000).holds is True
    half = [k % 2 == 0 for k in range(N)]
    v = cl.leaders_arrive(flags("leaders_all_arrived", half), 6000)
    assert v.holds is False and v.numbers["fraction"] == 0.5
    assert cl.leaders_arrive(flags("leaders_all_arrived", [True] * FEW), 6000).holds is None


def test_all_arrive_holds_when_every_kind_arrives():
    v = cl.all_arrive(flags("all_arrived", [True] * N), 6000)
    assert v.holds is True and v.numbers["spread"] == 0.0


def test_all_arrive_fails_when_few_arrive_or_one_kind_lags():
    assert cl.all_arrive(flags("all_arrived", [False] * N), 6000).holds is False
    # 95 % overall, but every failure is one kind of start (0.8 against 1.0)
    one_kind = [not (i % 4 == 2 and i // 4 == 0) for i in range(N)]
    v = cl.all_arrive(flags("all_arrived", one_kind), 6000)
    assert v.numbers["fraction"] == pytest.approx(0.95)
    assert v.holds is False and v.numbers["spread"] == pytest.approx(0.2)


def test_all_arrive_undecided_on_too_few_episodes():
    assert cl.all_arrive(flags("all_arrived", [True] * FEW), 6000).holds is None


def test_every_claim_has_a_statement_and_a_test():
    verdicts = [
        cl.directions(points([1.0] * N)),
        cl.arrival_paper(starts([1.0] * N, [1.0] * N)),
        cl.arrival_equivalent(starts([1.0] * N, [1.0] * N)),
        cl.slower_with_coa(rows32(), rows32(), 1500),
        cl.cluster_with_coa(rows32(), rows32()),
        cl.arrive_32(rows32(), rows32()),
        cl.leaders_guide(rows33([1.0] * N, [0.0] * N), rows33([1.0] * N, [0.0] * N)),
        cl.group_early(grouped([1] * N, [1] * N), 1.1),
        cl.leaders_arrive(flags("leaders_all_arrived", [True] * N), 6000),
        cl.all_arrive(flags("all_arrived", [True] * N), 6000),
    ]
    assert {v.claim for v in verdicts} == set(cl.STATEMENTS)
    for v in verdicts:
        assert v.test and v.summary


# ---------------------------------------------------------------------------- across seeds


def seed_verdicts(*holds):
    return [
        cl.Verdict("3.2-slower", h, {"ratio": 1.1}, "a test", f"seed {i}")
        for i, h in enumerate(holds)
    ]


def test_across_seeds_holds_only_when_every_seed_holds():
    v = cl.across_seeds(seed_verdicts(True, True, True))
    assert v.holds is True and v.claim == "3.2-slower"
    assert (v.numbers["held"], v.numbers["failed"], v.numbers["undecided"]) == (3, 0, 0)
    assert v.summary.startswith("holds for 3 of 3 seeds")


def test_across_seeds_fails_when_the_effect_reverses_in_one_seed():
    for holds in ((False, True, True), (True, True, False), (True, None, False)):
        v = cl.across_seeds(seed_verdicts(*holds))
        assert v.holds is False, holds
        assert v.numbers["failed"] == 1 and v.numbers["by_seed"] == list(holds)
        assert "fails for 1" in v.summary


def test_across_seeds_undecided_on_too_little_data():
    v = cl.across_seeds(seed_verdicts(None, None))
    assert v.holds is None and v.numbers["undecided"] == 2 and v.numbers["held"] == 0
    # one seed too short and no seed failing: not established for every seed, so undecided
    v = cl.across_seeds(seed_verdicts(True, None, True))
    assert v.holds is None
    assert (v.numbers["held"], v.numbers["failed"], v.numbers["undecided"]) == (2, 0, 1)
    assert v.summary.startswith("holds for 2 of 3 seeds (1 undecided)")


def test_across_seeds_of_one_seed_is_that_seed():
    for h in (True, False, None):
        assert cl.across_seeds(seed_verdicts(h)).holds is h
    assert cl.across_seeds(seed_verdicts(True)).summary.startswith("holds for 1 of 1 seed;")


def test_across_seeds_refuses_no_verdicts_and_mixed_claims():
    with pytest.raises(ValueError, match="at least one"):
        cl.across_seeds([])
    other = cl.Verdict("3.2-cluster", True, {}, "t", "s")
    with pytest.raises(ValueError, match="several claims"):
        cl.across_seeds([*seed_verdicts(True), other])


def test_group_early_thresholds_are_parameters():
    rows = grouped([3.5] * N, [2.5] * N)
    assert cl.group_early(rows, 1.1).holds is True  # today's 4 and 3
    assert cl.group_early(rows, 1.1, max_at_100=3.0).holds is False
    assert cl.group_early(rows, 1.1, max_at_500=2.0).holds is False
    v = cl.group_early(rows, 1.1, max_at_100=2.0, max_at_500=2.0)
    assert v.holds is False and "at most 2 at step 100" in v.test
