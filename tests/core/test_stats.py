"""core/stats.py against plain references on constructed inputs."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from core import stats

# Two-sided 95% Student t critical values t_{0.975, df} (printed tables).
T975 = {1: 12.706204736, 2: 4.302652730, 4: 2.776445105, 9: 2.262157163, 29: 2.045229642}
Z975 = 1.959963984540054


@pytest.mark.parametrize("df", sorted(T975))
def test_t_interval_matches_the_table(df):
    x = np.arange(df + 1, dtype=float) ** 1.5  # n = df + 1 distinct values
    m = sum(x) / len(x)
    s = math.sqrt(sum((v - m) ** 2 for v in x) / (len(x) - 1))
    half = T975[df] * s / math.sqrt(len(x))
    r = stats.t_interval(x)
    assert r.n == len(x) and r.mean == pytest.approx(m) and r.std == pytest.approx(s)
    assert r.lo == pytest.approx(m - half, rel=1e-8) and r.hi == pytest.approx(m + half, rel=1e-8)


def test_t_interval_edges():
    assert all(math.isnan(v) for v in stats.t_interval([])[:4])
    one = stats.t_interval([3.0])
    assert one.mean == 3.0 and one.std == 0.0 and math.isnan(one.lo) and math.isnan(one.hi)
    const = stats.t_interval([2.0, 2.0, 2.0])
    assert (const.lo, const.hi) == (2.0, 2.0)
    skip = stats.t_interval([1.0, np.nan, 3.0])  # NaN is missing, not a value
    assert skip.n == 2 and skip.mean == 2.0


def wilson_reference(k, n, z=Z975):
    p = k / n
    d = 1 + z * z / n
    c = (p + z * z / (2 * n)) / d
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / d
    return max(0.0, c - half), min(1.0, c + half)


@pytest.mark.parametrize("k,n", [(0, 10), (1, 10), (5, 10), (10, 10), (3, 2000), (0, 1), (999, 1000)])
def test_wilson_matches_the_formula(k, n):
    r = stats.wilson_interval(k, n)
    lo, hi = wilson_reference(k, n)
    assert r.p == k / n and r.lo == pytest.approx(lo, abs=1e-12) and r.hi == pytest.approx(hi, abs=1e-12)
    assert 0.0 <= r.lo <= r.p <= r.hi <= 1.0


def test_wilson_edges():
    assert math.isnan(stats.wilson_interval(0, 0).p)
    with pytest.raises(ValueError):
        stats.wilson_interval(3, 2)
    assert stats.proportion([True, False, False, True]) == stats.wilson_interval(2, 4)


def rolling_reference(x, w):
    mean, std = [], []
    for i in range(len(x)):
        win = [v for v in x[max(0, i - w + 1): i + 1] if math.isfinite(v)]
        if not win:
            mean.append(math.nan)
            std.append(math.nan)
            continue
        m = sum(win) / len(win)
        mean.append(m)
        std.append(math.sqrt(sum((v - m) ** 2 for v in win) / len(win)))
    return np.array(mean), np.array(std)


@settings(max_examples=60, deadline=None)
@given(x=st.lists(st.floats(-1e3, 1e3) | st.just(math.nan), max_size=60), w=st.integers(1, 25))
def test_rolling_equals_a_loop(x, w):
    m, s = stats.rolling(x, w)
    rm, rs = rolling_reference(x, w)
    np.testing.assert_allclose(m, rm, rtol=1e-9, atol=1e-7)
    np.testing.assert_allclose(s, rs, rtol=1e-6, atol=1e-5)


def test_rolling_of_large_offset_values_keeps_its_precision():
    x = 1e8 + np.array([0.0, 1.0, 2.0, 3.0] * 50)
    m, s = stats.rolling(x, 4)
    np.testing.assert_allclose(s[3:], np.std([0.0, 1.0, 2.0, 3.0]), rtol=1e-9)
    with pytest.raises(ValueError):
        stats.rolling(x, 0)


def test_across_seeds_equals_a_loop():
    a = np.array([[1.0, 2.0, np.nan, 4.0, np.nan],
                  [3.0, np.nan, np.nan, 8.0, np.nan],
                  [5.0, 6.0, np.nan, 0.0, 7.0]])
    mean, std, n = stats.across_seeds(a)
    for j in range(a.shape[1]):
        col = [v for v in a[:, j] if math.isfinite(v)]
        assert n[j] == len(col)
        if not col:
            assert math.isnan(mean[j]) and math.isnan(std[j])
            continue
        m = sum(col) / len(col)
        assert mean[j] == pytest.approx(m)
        ref = math.sqrt(sum((v - m) ** 2 for v in col) / (len(col) - 1)) if len(col) > 1 else 0.0
        assert std[j] == pytest.approx(ref)
    with pytest.raises(ValueError):
        stats.across_seeds([1.0, 2.0])


def ranks(v):
    order = sorted(range(len(v)), key=lambda i: v[i])
    r = [0.0] * len(v)
    i = 0
    while i < len(order):
        j = i
        while j + 1 < len(order) and v[order[j + 1]] == v[order[i]]:
            j += 1
        for t in range(i, j + 1):
            r[order[t]] = (i + j) / 2 + 1  # ties share the average rank
        i = j + 1
    return r


def pearson(a, b):
    ma, mb = sum(a) / len(a), sum(b) / len(b)
    cov = sum((x - ma) * (y - mb) for x, y in zip(a, b, strict=True))
    return cov / math.sqrt(sum((x - ma) ** 2 for x in a) * sum((y - mb) ** 2 for y in b))


@pytest.mark.parametrize("x,y", [([1, 2, 3, 4, 5], [5, 6, 7, 8, 7]), ([1, 2, 2, 3, 9, 4], [3, 1, 2, 2, 8, 5]),
                                 ([1, 2, 3, 4], [4, 3, 2, 1])])
def test_rank_correlation_is_pearson_of_ranks(x, y):
    rho, p = stats.rank_correlation(x, y)
    assert rho == pytest.approx(pearson(ranks(x), ranks(y)))
    assert 0.0 <= p <= 1.0


def test_rank_correlation_edges():
    assert math.isnan(stats.rank_correlation([1, 2], [2, 1])[0])
    assert math.isnan(stats.rank_correlation([1, 1, 1], [1, 2, 3])[0])
    rho, _ = stats.rank_correlation([1, 2, np.nan, 3], [1, 2, 0, 3])  # the NaN pair is dropped
    assert rho == pytest.approx(1.0)
    with pytest.raises(ValueError):
        stats.rank_correlation([1, 2, 3], [1, 2])


def test_json_summaries():
    s = stats.mean_summary([1.0, 2.0, 3.0])
    assert s["mean"] == 2.0 and s["n"] == 3 and s["ci95"][0] < 2.0 < s["ci95"][1]
    assert stats.mean_summary([1.0])["ci95"] is None
    f = stats.proportion_summary([True, False])
    assert f["rate"] == 0.5 and f["ci95"] == pytest.approx(list(wilson_reference(1, 2)))
    assert stats.proportion_summary([]) == {"rate": None, "ci95": None, "n": 0}


def test_rolling_of_a_prefix_is_the_prefix_of_rolling():
    """A page of a curve (the points up to some episode) gets exactly the whole curve's numbers."""
    x = np.random.default_rng(3).normal(5.0, 2.0, 200)
    m, s = stats.rolling(x, 20)
    for k in (1, 7, 23, 150):
        mk, sk = stats.rolling(x[:k], 20)
        assert np.array_equal(mk, m[:k]) and np.array_equal(sk, s[:k])
