"""The statistics htlab reports, computed once (on the server) with scipy.stats.

- `t_interval`: mean, sample std and Student's t confidence interval of the mean.
- `wilson_interval`: a proportion (failure rate) with its Wilson score interval.
- `rolling`: trailing mean and population std over the last `window` values (a learning curve's smoothing).
- `across_seeds`: per index, mean and sample std across aligned series (seeds of one design).
- `rank_correlation`: Spearman's rho with its p-value.

Missing values are NaN. An interval that does not exist (no data; a t-interval of one value)
is NaN, never a made-up zero-width one.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from scipy import stats as sps

CONFIDENCE = 0.95


class MeanCI(NamedTuple):
    mean: float
    std: float  # sample std (ddof=1); 0 for one value
    lo: float
    hi: float
    n: int


class Proportion(NamedTuple):
    p: float
    lo: float
    hi: float
    n: int


def _finite(x) -> np.ndarray:
    a = np.asarray(x, dtype=float).ravel()
    return a[np.isfinite(a)]


def t_interval(x, confidence: float = CONFIDENCE) -> MeanCI:
    """Mean of the finite values of `x` with Student's t interval (n - 1 degrees of freedom)."""
    a = _finite(x)
    n = len(a)
    if n == 0:
        return MeanCI(math.nan, math.nan, math.nan, math.nan, 0)
    m = float(a.mean())
    if n == 1:
        return MeanCI(m, 0.0, math.nan, math.nan, 1)
    s = float(a.std(ddof=1))
    if s == 0.0:
        return MeanCI(m, 0.0, m, m, n)
    lo, hi = sps.t.interval(confidence, n - 1, loc=m, scale=s / math.sqrt(n))
    return MeanCI(m, s, float(lo), float(hi), n)


def wilson_interval(k: int, n: int, confidence: float = CONFIDENCE) -> Proportion:
    """k successes in n trials: the rate and its Wilson score interval (never outside [0, 1])."""
    k, n = int(k), int(n)
    if n <= 0:
        return Proportion(math.nan, math.nan, math.nan, 0)
    if not 0 <= k <= n:
        raise ValueError(f"k must be in 0..n, got k={k}, n={n}")
    ci = sps.binomtest(k, n).proportion_ci(confidence_level=confidence, method="wilson")
    return Proportion(k / n, max(0.0, float(ci.low)), min(1.0, float(ci.high)), n)


def proportion(flags, confidence: float = CONFIDENCE) -> Proportion:
    """`wilson_interval` of a boolean array."""
    f = np.asarray(flags, dtype=bool).ravel()
    return wilson_interval(int(f.sum()), len(f), confidence)


def rolling(values, window: int = 20) -> tuple[np.ndarray, np.ndarray]:
    """Trailing mean and population std over the last `window` values (fewer at the start).
    NaNs are skipped inside a window; a window with no finite value gives NaN."""
    if int(window) < 1:
        raise ValueError(f"window must be >= 1, got {window}")
    x = np.asarray(values, dtype=float).ravel()
    ok = np.isfinite(x)
    if not ok.any():
        return np.full(len(x), math.nan), np.full(len(x), math.nan)
    # Sums centred on the first value: no cancellation in the variance for large values, and each output
    # depends on the values up to it only (a page of a curve gets the same numbers as the whole curve).
    shift = float(x[ok][0])
    v = np.where(ok, x - shift, 0.0)
    c0 = np.concatenate([[0], np.cumsum(ok)])
    c1 = np.concatenate([[0.0], np.cumsum(v)])
    c2 = np.concatenate([[0.0], np.cumsum(v * v)])
    hi = np.arange(1, len(x) + 1)
    lo = np.maximum(0, hi - int(window))
    cnt = c0[hi] - c0[lo]
    with np.errstate(invalid="ignore", divide="ignore"):
        mu = (c1[hi] - c1[lo]) / cnt
        sq = (c2[hi] - c2[lo]) / cnt
        var = sq - mu * mu
    # below the rounding of the sums a variance is 0 (a constant window after a far-off first value)
    var = np.where(var > 64 * np.finfo(float).eps * sq, var, 0.0)
    mean = np.where(cnt > 0, mu + shift, math.nan)
    std = np.where(cnt > 0, np.sqrt(np.maximum(var, 0.0)), math.nan)
    return mean, std


def across_seeds(series) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per index of aligned series [k, T] (NaN where a series has no value): the mean, the sample std
    across the series that have one (0 where only one does, NaN where none does) and that count."""
    a = np.asarray(series, dtype=float)
    if a.ndim != 2:
        raise ValueError(f"series must be a [k, T] array, got shape {a.shape}")
    ok = np.isfinite(a)
    n = ok.sum(axis=0)
    z = np.where(ok, a, 0.0)
    with np.errstate(invalid="ignore", divide="ignore"):
        mean = z.sum(axis=0) / n
        dev = np.where(ok, a - mean, 0.0)
        var = (dev * dev).sum(axis=0) / (n - 1)
    mean = np.where(n > 0, mean, math.nan)
    std = np.where(n > 1, np.sqrt(np.maximum(var, 0.0)), np.where(n == 1, 0.0, math.nan))
    return mean, std, n


def rank_correlation(x, y) -> tuple[float, float]:
    """Spearman's rank correlation of paired values (pairs with a NaN dropped) and its two-sided p-value;
    NaN for fewer than 3 pairs or a constant side."""
    a, b = np.asarray(x, dtype=float).ravel(), np.asarray(y, dtype=float).ravel()
    if a.shape != b.shape:
        raise ValueError(f"x and y must pair up, got {a.shape} and {b.shape}")
    ok = np.isfinite(a) & np.isfinite(b)
    a, b = a[ok], b[ok]
    if len(a) < 3 or np.ptp(a) == 0 or np.ptp(b) == 0:
        return math.nan, math.nan
    res = sps.spearmanr(a, b)
    return float(res.statistic), float(res.pvalue)


def mean_summary(x, confidence: float = CONFIDENCE) -> dict:
    """JSON-ready {mean, std, ci95, n} of `t_interval` (None for what does not exist)."""
    r = t_interval(x, confidence)
    return {"mean": _num(r.mean), "std": _num(r.std), "ci95": _pair(r.lo, r.hi), "n": r.n}


def proportion_summary(flags, confidence: float = CONFIDENCE) -> dict:
    """JSON-ready {rate, ci95, n} of `proportion`."""
    r = proportion(flags, confidence)
    return {"rate": _num(r.p), "ci95": _pair(r.lo, r.hi), "n": r.n}


def _num(x: float) -> float | None:
    return float(x) if math.isfinite(x) else None


def _pair(lo: float, hi: float) -> list[float] | None:
    return [float(lo), float(hi)] if math.isfinite(lo) and math.isfinite(hi) else None
