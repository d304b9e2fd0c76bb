"""The statistics the claims use: paired and unpaired rank tests, t intervals, equivalence.

Every function takes plain sequences (NaN or None for a missing value), drops what it cannot
use and returns None where a number cannot be computed, so a claim can tell "too little data"
from "the effect is absent". The tests themselves are SciPy's.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Mapping, Sequence
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray
from scipy import stats

__all__ = [
    "by_kind",
    "column",
    "finite",
    "fmt",
    "mann_whitney",
    "mean_ci",
    "nanmax",
    "nanmean",
    "nanmedian",
    "paired",
    "paired_wilcoxon",
    "rank_biserial",
    "sign_counts",
    "tost_paired",
]

Alternative = Literal["two-sided", "less", "greater"]


def column(rows: Iterable[Mapping[str, Any]], key: str) -> list[float]:
    """``row[key]`` of every row as float, NaN where missing or None."""
    return [math.nan if r.get(key) is None else float(r[key]) for r in rows]


def finite(values: Sequence[float] | NDArray[np.float64]) -> NDArray[np.float64]:
    """The finite values of ``values``, flattened."""
    v = np.asarray(values, dtype=float).ravel()
    return v[np.isfinite(v)]


def _over_finite(fn: Callable[[NDArray[np.float64]], Any], values: Any) -> float:
    """``fn`` over the finite values, NaN (without a warning) when there are none."""
    v = finite(values)
    return float(fn(v)) if v.size else math.nan


def nanmean(values: Any) -> float:
    """Mean of the finite values (NaN when there are none)."""
    return _over_finite(np.mean, values)


def nanmedian(values: Any) -> float:
    """Median of the finite values (NaN when there are none)."""
    return _over_finite(np.median, values)


def nanmax(values: Any) -> float:
    """Largest finite value (NaN when there are none)."""
    return _over_finite(np.max, values)


def paired(
    a: Sequence[Mapping[str, Any]], b: Sequence[Mapping[str, Any]], key: str, by: Sequence[str]
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """``key`` of the rows of ``a`` and ``b`` that share the values of ``by`` (the same start),
    both finite, in the order of ``a``."""
    index = {tuple(r[k] for k in by): r for r in b}
    xs, ys = [], []
    for r in a:
        other = index.get(tuple(r[k] for k in by))
        if other is None or r.get(key) is None or other.get(key) is None:
            continue
        x, y = float(r[key]), float(other[key])
        if math.isfinite(x) and math.isfinite(y):
            xs.append(x)
            ys.append(y)
    return np.array(xs), np.array(ys)


def paired_wilcoxon(a: Any, b: Any, alternative: Alternative) -> float | None:
    """Wilcoxon signed-rank p of ``a - b`` (paired), None when every pair is equal or < 2."""
    x, y = np.asarray(a, float), np.asarray(b, float)
    ok = np.isfinite(x) & np.isfinite(y)
    if ok.sum() < 2 or np.all(x[ok] == y[ok]):
        return None
    return float(stats.wilcoxon(x[ok], y[ok], alternative=alternative).pvalue)


def rank_biserial(a: Any, b: Any) -> float | None:
    """Matched-pairs rank-biserial correlation of ``a - b``: (W+ - W-) / (W+ + W-), in [-1, 1].

    The effect size that goes with the signed-rank test: +1 when every non-zero difference is
    positive, 0 when the ranks balance. Zero differences are left out, as the test does.
    """
    d = np.asarray(a, float) - np.asarray(b, float)
    d = d[np.isfinite(d) & (d != 0)]
    if not d.size:
        return None
    ranks = stats.rankdata(np.abs(d))
    return float((ranks[d > 0].sum() - ranks[d < 0].sum()) / ranks.sum())


def mean_ci(values: Any, level: float = 0.95) -> tuple[float, float, float] | None:
    """Mean and its two-sided ``level`` t interval, ``(mean, low, high)``; None for < 2 values."""
    v = finite(values)
    if v.size < 2:
        return None
    m = float(v.mean())
    if np.all(v == v[0]):
        return m, m, m
    lo, hi = stats.ttest_1samp(v, m).confidence_interval(level)
    return m, float(lo), float(hi)


def tost_paired(differences: Any, margin: float) -> float | None:
    """p of the two one-sided t tests that the mean paired difference lies in (-margin, margin).

    The larger of the p-values of H0: mean <= -margin and of H0: mean >= +margin; below alpha,
    the two are equivalent within the margin at level alpha. With no spread the mean is known
    exactly: p is 0 inside the margin and 1 outside. None for fewer than two differences.
    """
    d = finite(differences)
    if d.size < 2 or not margin > 0:
        return None
    if np.all(d == d[0]):
        return 0.0 if abs(float(d[0])) < margin else 1.0
    low = stats.ttest_1samp(d, -margin, alternative="greater").pvalue
    high = stats.ttest_1samp(d, margin, alternative="less").pvalue
    return float(max(low, high))


def mann_whitney(a: Any, b: Any, alternative: Alternative) -> float | None:
    """Mann-Whitney U p of the finite values of ``a`` against ``b``, None if either is empty."""
    x, y = finite(a), finite(b)
    if not (x.size and y.size):
        return None
    return float(stats.mannwhitneyu(x, y, alternative=alternative).pvalue)


def by_kind(rows: Sequence[Mapping[str, Any]], key: str, kinds: Iterable[str]) -> dict[str, float]:
    """Mean of ``row[key]`` over the rows of each kind of start (NaN for a kind with none)."""
    out = {}
    for kind in kinds:
        out[kind] = nanmean(
            [float(r[key]) for r in rows if r["kind"] == kind and r.get(key) is not None]
        )
    return out


def sign_counts(differences: Any) -> tuple[int, int]:
    """How many finite differences are positive and how many negative."""
    d = finite(differences)
    return int((d > 0).sum()), int((d < 0).sum())


def fmt(x: Any, spec: str = ".3g") -> str:
    """A number for the report: 'n/a' for None or NaN, 'yes'/'no' for booleans."""
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "n/a"
    if isinstance(x, bool | np.bool_):
        return "yes" if x else "no"
    if isinstance(x, int | np.integer):
        return str(int(x))
    return format(float(x), spec)
