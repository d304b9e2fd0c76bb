"""The statistics behind the claims, against their definitions."""

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from scipy import stats as sps

from crestrl.reproduce import stats


def test_tost_is_the_larger_of_the_two_one_sided_t_tests():
    rng = np.random.default_rng(0)
    d = rng.normal(0.2, 1.0, 200)
    low = sps.ttest_1samp(d, -0.5, alternative="greater").pvalue
    high = sps.ttest_1samp(d, 0.5, alternative="less").pvalue
    assert stats.tost_paired(d, 0.5) == pytest.approx(max(low, high))
    assert stats.tost_paired(d, 0.5) < 0.05 < stats.tost_paired(d, 0.05)


def test_tost_without_spread_and_without_data():
    assert stats.tost_paired([0.1] * 5, 0.5) == 0.0
    assert stats.tost_paired([0.9] * 5, 0.5) == 1.0
    assert stats.tost_paired([1.0], 0.5) is None
    assert stats.tost_paired([1.0, 2.0], 0.0) is None


@given(st.lists(st.floats(-100, 100), min_size=2, max_size=40))
def test_mean_ci_contains_the_mean(values):
    m, lo, hi = stats.mean_ci(values)
    assert m == pytest.approx(np.mean(values))
    assert lo <= m + 1e-9 and m - 1e-9 <= hi


def test_mean_ci_is_the_t_interval():
    x = [1.0, 2.0, 4.0, 8.0]
    m, lo, hi = stats.mean_ci(x)
    half = sps.t.ppf(0.975, 3) * np.std(x, ddof=1) / 2
    assert (lo, hi) == pytest.approx((m - half, m + half))
    assert stats.mean_ci([3.0]) is None


def test_rank_biserial_signs_and_zeros():
    assert stats.rank_biserial([2, 3, 4], [1, 1, 1]) == 1.0
    assert stats.rank_biserial([1, 1, 1], [2, 3, 4]) == -1.0
    assert stats.rank_biserial([1, 2], [1, 2]) is None
    # +1 (rank 1) and -2 (rank 2): (1 - 2) / 3
    assert stats.rank_biserial([2, 0], [1, 2]) == pytest.approx(-1 / 3)


def test_paired_matches_rows_by_key_and_drops_missing():
    a = [{"k": 0, "v": 1.0}, {"k": 1, "v": None}, {"k": 2, "v": 3.0}, {"k": 3, "v": 4.0}]
    b = [{"k": 3, "v": 40.0}, {"k": 0, "v": 10.0}, {"k": 1, "v": 20.0}, {"k": 2, "v": math.nan}]
    x, y = stats.paired(a, b, "v", ("k",))
    assert x.tolist() == [1.0, 4.0] and y.tolist() == [10.0, 40.0]


def test_paired_wilcoxon_direction_and_undecidable():
    a, b = np.arange(10.0) + 1.0, np.arange(10.0)
    assert stats.paired_wilcoxon(a, b, "greater") < 0.01 < stats.paired_wilcoxon(a, b, "less")
    assert stats.paired_wilcoxon(a, a, "greater") is None
