"""The per-variant statistics of a study: seed-level intervals, scores, histograms, curve bands, onsets.

95% intervals come from core.stats: across seeds (Student t) when there are at least 3, else across
the pooled trials (t for means, Wilson for the failure rate).
"""

from __future__ import annotations

import numpy as np

from core import stats
from core.evaluation.evaluate import TrialResults, mean_ci
from core.stats import rolling


def seed_ci(per_seed: list[float], pooled: np.ndarray) -> tuple[float, float, float, str]:
    """Mean with a 95% CI across seeds (t-interval) when there are >= 3, else across pooled trials."""
    m = float(np.mean(pooled))
    if len(per_seed) >= 3:
        ci = stats.t_interval(per_seed)
        # the seed means' mean is the pooled mean (equal trials per seed); its interval spans the seed spread
        return m, m - (ci.mean - ci.lo), m + (ci.hi - ci.mean), "seeds"
    _, _, lo, hi = mean_ci(pooled)
    return m, lo, hi, "trials"


def variant_stats(trials: list[TrialResults]) -> dict:
    score = np.concatenate([t.score for t in trials])
    comp = np.concatenate([t.completion_step for t in trials])
    failed = np.concatenate([t.failed for t in trials])
    m, lo, hi, basis = seed_ci([float(t.score.mean()) for t in trials], score)
    fr, flo, fhi, _ = seed_ci([float(t.failed.mean()) for t in trials], failed.astype(float))
    if len(trials) < 3:  # pooled trials: a proportion's interval is Wilson's, never a normal one
        w = stats.proportion(failed)
        flo, fhi = w.lo, w.hi
    done = comp >= 0
    cm = float(comp[done].mean()) if done.any() else None
    cs = float(comp[done].std(ddof=1)) if done.sum() > 1 else None
    per_seed_std = [float(t.score.std(ddof=1)) for t in trials]
    sd, sdlo, sdhi, _ = seed_ci(per_seed_std, np.array(per_seed_std))
    only = completion_only(trials)
    return {
        # std: the trial spread within a seed, averaged over seeds (pooling would count seed spread as noise)
        "mean": m, "ci95": [lo, hi], "ci_basis": basis, "std": sd, "std_per_seed": per_seed_std,
        "std_pooled": float(score.std(ddof=1)), "std_ci95": [sdlo, sdhi] if len(trials) >= 3 else None,
        "failure_rate": fr, "failure_ci95": [max(0.0, flo), min(1.0, fhi)],
        "completion_step_mean": cm, "completion_step_std": cs, "completed": float(done.mean()),
        "seeds": len(trials), "trials": int(len(score)),
        "seed_means": [float(t.score.mean()) for t in trials], **only,
    }


def completion_only(trials: list[TrialResults]) -> dict:
    """The completion-only score (system_w = 0) with the same seed-level interval as the score; None when
    a run's trials did not record it."""
    if any(t.completion_score is None for t in trials):
        return {"completion_score": None, "completion_score_ci95": None}
    m, lo, hi, _ = seed_ci([float(t.completion_score.mean()) for t in trials],
                           np.concatenate([t.completion_score for t in trials]))
    return {"completion_score": m, "completion_score_ci95": [lo, hi]}


def histogram(scores: np.ndarray, bins: int = 30, lo: float | None = None, hi: float | None = None) -> dict:
    counts, edges = np.histogram(scores, bins=bins, range=(lo, hi) if lo is not None else None)
    return {"counts": counts.tolist(), "edges": edges.tolist()}


def curve_band(curves: list[list[dict]], key: str, points: int = 150, window: int = 20) -> dict:
    """Rolling mean per seed, then mean and std across seeds, downsampled to <= `points`."""
    rolled = np.stack([rolling([r[key] for r in c], window)[0] for c in curves])
    idx = np.unique(np.linspace(0, rolled.shape[1] - 1, min(points, rolled.shape[1])).astype(int))
    return {"episode": idx.tolist(), "mean": rolled.mean(0)[idx].tolist(), "std": rolled.std(0)[idx].tolist()}


def onset_episode(curve: list[dict], threshold: float, key: str = "system_score", window: int = 20) -> int | None:
    """First episode whose rolling mean reaches `threshold`: when a team "starts getting reward"."""
    m, _ = rolling([r[key] for r in curve], window)
    hit = np.nonzero(m >= threshold)[0]
    return int(hit[0]) if len(hit) else None


ONSET_WINDOW = 20  # episodes of the rolling mean
ONSET_EXPLORE = 20  # the first episodes (epsilon ~ 1: the random policy) give the random level


def onset_threshold(curves: dict[str, list[list[dict]]], key: str = "belief_reward") -> tuple[float, float, float]:
    """(threshold, random level, best level). Random level: the highest team's seed-mean `key` over its first
    ONSET_EXPLORE episodes (exploration, epsilon ~ 1); best level: the highest seed-mean rolling `key` of any
    team. The threshold is halfway between: clearly above what the random policy gets."""
    rand = max(float(np.mean([np.mean([r[key] for r in c[:ONSET_EXPLORE]]) for c in cs])) for cs in curves.values())
    best = max(float(np.max(np.mean([rolling([r[key] for r in c], ONSET_WINDOW)[0] for c in cs], axis=0)))
               for cs in curves.values())
    return rand + 0.5 * max(best - rand, 0.0), rand, best


def onsets(curves: dict[str, list[list[dict]]], threshold: float, key: str = "belief_reward") -> dict[str, dict]:
    """Per team: each seed's onset episode (never reached: the curve's length, censored), their mean and
    95% t-interval across seeds (None below 3 seeds)."""
    out = {}
    for k, cs in curves.items():
        per = [onset_episode(c, threshold, key, ONSET_WINDOW) for c in cs]
        per = [len(c) if o is None else o for o, c in zip(per, cs, strict=True)]
        ci = stats.t_interval(per)
        out[k] = {"mean": float(np.mean(per)), "ci95": [ci.lo, ci.hi] if len(per) >= 3 else None, "per_seed": per}
    return out


def leave_one_seed_out(claims, by_variant: dict[str, list[str]], results: dict[str, dict]) -> list[dict]:
    """Per claim, its verdict with each seed left out in turn (runs are labelled "<variant>/s<seed>"), and
    `stable`: whether every such verdict is the verdict of all seeds. Below 3 seeds there is nothing to
    leave out (the intervals need 3): `without_seed` is then {} and `stable` None."""
    seeds = sorted({lab.rsplit("/s", 1)[1] for labs in by_variant.values() for lab in labs}, key=int)
    full = [c.evaluate(*_stats_curves(by_variant, results))["verdict"] for c in claims] if len(seeds) >= 3 else None
    if full is None:
        return [{"without_seed": {}, "stable": None} for _ in claims]
    out = [{"without_seed": {}} for _ in claims]
    for s in seeds:
        sub = {v: [lab for lab in labs if lab.rsplit("/s", 1)[1] != s] for v, labs in by_variant.items()}
        st, cu = _stats_curves(sub, results)
        for o, c in zip(out, claims, strict=True):
            o["without_seed"][s] = c.evaluate(st, cu)["verdict"]
    for o, v in zip(out, full, strict=True):
        o["stable"] = all(x == v for x in o["without_seed"].values())
    return out


def _stats_curves(by_variant: dict[str, list[str]], results: dict[str, dict]) -> tuple[dict, dict]:
    return ({v: variant_stats([results[lab]["trials"] for lab in labs]) for v, labs in by_variant.items()},
            {v: [results[lab]["curve"] for lab in labs] for v, labs in by_variant.items()})
