"""A sweep's summary (core/experiments/sweep.py plans it): per point, statistics across seeds with 95% intervals
(core.stats), the baselines and potential beside them (core.experiments.pipeline.beside), an across-seed band of the
learning curve, the grid of a two-field sweep; and `chart_rows`, each chart's rows for its CSV.
Nothing here imports core.experiments.sweep (it summarises any plan with `spec` and `points` as SweepPlan has them)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from core import stats
from core.experiments import pipeline
from core.spec.specs import to_dict

CURVE_POINTS = 150  # a learning curve's band is downsampled to at most this many episodes
CURVE_WINDOW = 20  # trailing window of the curve's rolling mean (core.stats.rolling)


def value_text(field: str, v: Any) -> str:
    if v is None:
        return "rational" if field == "theta" else "off"
    return f"{v:g}" if isinstance(v, float) else str(v)



def _opt(x: float | None) -> float:
    return math.nan if x is None else float(x)


def curve_band(curves: list[list[dict]], key: str = "system_score") -> dict:
    """Each seed's trailing mean (core.stats.rolling), then per episode the mean, sample std and count
    across seeds (core.stats.across_seeds), at <= CURVE_POINTS episodes."""
    if not curves or not any(curves):
        return {"episode": [], "mean": [], "std": [], "n": []}
    length = max(len(c) for c in curves)
    rolled = np.full((len(curves), length), math.nan)
    for k, c in enumerate(curves):
        if c:
            rolled[k, :len(c)] = stats.rolling([r[key] for r in c], CURVE_WINDOW)[0]
    mean, std, n = stats.across_seeds(rolled)
    idx = np.unique(np.linspace(0, length - 1, min(CURVE_POINTS, length)).round().astype(int))
    longest = max(curves, key=len)
    return {"episode": [int(longest[i]["episode"]) for i in idx], "mean": [stats._num(mean[i]) for i in idx],
            "std": [stats._num(std[i]) for i in idx], "n": [int(n[i]) for i in idx]}


def _rate(per_seed: list[float]) -> dict:
    """A rate's mean across seeds with its t-interval, clipped to [0, 1] (where a rate lives)."""
    s = stats.mean_summary(per_seed)
    if s["ci95"]:
        s["ci95"] = [max(0.0, s["ci95"][0]), min(1.0, s["ci95"][1])]
    return s


def _at_least(s: dict, lo: float) -> dict:
    """An interval clipped to where the values live (a completion step is >= 1)."""
    if s["ci95"]:
        s["ci95"] = [max(lo, s["ci95"][0]), s["ci95"][1]]
    return s


def point_stats(results: dict[str, dict], labels: list[str]) -> dict:
    """A point's statistics across its seeds: per seed the trials' mean (score, failure rate, completion
    step of the completed trials, the shares of the way from random to the potential and to the planner),
    then a t-interval across seeds; the failure rate also pooled over every trial (Wilson)."""
    trials = [results[lab]["trials"] for lab in labels]
    reports = [(results[lab].get("report") or {}).get("team") or {} for lab in labels]
    comp = [float(t.completion_step[t.completion_step >= 0].mean()) if (t.completion_step >= 0).any() else math.nan
            for t in trials]
    out = {
        "score": stats.mean_summary([float(t.score.mean()) for t in trials]),
        "failure_rate": _rate([float(t.failed.mean()) for t in trials]),
        "failure_pooled": stats.proportion_summary(np.concatenate([t.failed for t in trials])),
        "completion_step": _at_least(stats.mean_summary(comp), 1.0),
        "completed": _rate([float((t.completion_step >= 0).mean()) for t in trials]),
        "potential_fraction": stats.mean_summary([_opt(r.get("potential_fraction")) for r in reports]),
        "planner_fraction": stats.mean_summary([_opt(r.get("planner_fraction")) for r in reports]),
        "seed_scores": [float(t.score.mean()) for t in trials],
        "trials": int(sum(len(t.score) for t in trials)),
    }
    # the completion-only score (system_w = 0), where core.evaluation.evaluate's summaries record it
    vals = [r.get("completion_score") for r in reports]
    if any(v is not None for v in vals):
        out["completion_score"] = stats.mean_summary([_opt(v) for v in vals])
    return out


def summarize(p, results: dict[str, dict]) -> dict:
    spec = p.spec
    by_variant = p.by_variant()
    points = []
    for pt in p.points:
        labels = by_variant[pt.label]
        st = point_stats(results, labels)
        near = pipeline.beside(results, labels, st["score"]["mean"])
        # beside() gives the fractions of the seeds' mean score; the across-seed intervals are point_stats'
        near["potential_fraction_of_mean"] = near.pop("potential_fraction", None)
        near["planner_fraction_of_mean"] = near.pop("planner_fraction", None)
        curves = [results[lab]["curve"] for lab in labels]
        points.append({
            "index": list(pt.index), "label": pt.label, "values": list(pt.values), "runs": labels, "seeds": len(labels),
            **st, **near,
            "curve": {"system_score": curve_band(curves, "system_score"),
                      "belief_reward": curve_band(curves, "belief_reward")},
        })
    axes = [{"field": v.field, "label": v.label, "agents": list(v.agents) if v.agents else None,
             "values": list(v.values), "labels": [value_text(v.field, x) for x in v.values]} for v in spec.vary]
    return _clean({
        "name": spec.name, "vary": axes, "shape": list(spec.shape), "seeds": spec.seeds,
        "seed_list": [spec.base.seed + k for k in range(spec.seeds)], "episodes": spec.base.episodes,
        "trials": spec.trials, "runs_total": spec.runs, "base": _brief(spec.base), "points": points,
        "grid": grid(spec, points),
    })


def _clean(x: Any) -> Any:
    """Strict JSON: NaN (an interval that does not exist) becomes None, tuples lists, numpy scalars numbers."""
    if isinstance(x, dict):
        return {k: _clean(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_clean(v) for v in x]
    if isinstance(x, np.generic):
        x = x.item()
    if isinstance(x, float) and not math.isfinite(x):
        return None
    return x


def _brief(cfg) -> dict:
    return {"preset": cfg.preset, "team": to_dict(cfg.team), "scenario": cfg.scenario.name or "custom",
            "reward": cfg.reward, "episodes": cfg.episodes}


GRID_METRICS = {"score": ("score", "mean"), "failure_rate": ("failure_rate", "mean"),
                "completion_step": ("completion_step", "mean"), "potential_fraction": ("potential_fraction", "mean"),
                "planner_fraction": ("planner_fraction", "mean")}


def grid(spec, points: list[dict]) -> dict | None:
    """A two-field sweep as heatmaps: z[metric][j][i] for x = the first field's i-th value, y = the second's j-th."""
    if len(spec.vary) != 2:
        return None
    nx, ny = spec.shape
    z = {m: [[None] * nx for _ in range(ny)] for m in GRID_METRICS}
    for pt in points:
        i, j = pt["index"]
        for m, (a, b) in GRID_METRICS.items():
            z[m][j][i] = pt[a][b]
    return {"x": [value_text(spec.vary[0].field, x) for x in spec.vary[0].values],
            "y": [value_text(spec.vary[1].field, x) for x in spec.vary[1].values],
            "x_label": spec.vary[0].label, "y_label": spec.vary[1].label, "z": z}


CHARTS = ("score", "failure", "completion", "curves", "points")


def _ci(row: dict, name: str, s: dict | None) -> None:
    s = s or {}
    ci = s.get("ci95") or [None, None]
    row[f"{name}_mean"], row[f"{name}_ci95_low"], row[f"{name}_ci95_high"] = s.get("mean"), ci[0], ci[1]


def chart_rows(summary: dict, chart: str) -> tuple[list[str], list[dict]]:
    """(columns, rows) of one chart of a sweep summary: exactly the numbers the chart draws."""
    if chart not in CHARTS:
        raise ValueError(f"chart: unknown {chart!r}; known: {', '.join(CHARTS)}")
    dims = [a["label"] for a in summary["vary"]]
    rows: list[dict] = []
    for pt in summary["points"]:
        head = {"point": pt["label"], **{d: value_text(a["field"], x) if x is None else x
                                         for d, a, x in zip(dims, summary["vary"], pt["values"], strict=True)},
                "seeds": pt["seeds"]}
        if chart == "curves":
            c = pt["curve"]["system_score"]
            rows += [{**head, "episode": e, "score_mean": m, "score_std": s, "n": n}
                     for e, m, s, n in zip(c["episode"], c["mean"], c["std"], c["n"], strict=True)]
            continue
        row = dict(head)
        if chart in ("score", "points"):
            _ci(row, "score", pt["score"])
            if "completion_score" in pt:
                _ci(row, "completion_score", pt["completion_score"])
            _ci(row, "potential_fraction", pt["potential_fraction"])
            _ci(row, "planner_fraction", pt.get("planner_fraction"))
            for b, s in pt.get("baselines", {}).items():
                row[f"{b}_mean"] = s.get("mean")
        if chart in ("failure", "points"):
            _ci(row, "failure_rate", pt["failure_rate"])
            fp = pt["failure_pooled"]
            row["failure_pooled"], row["failure_pooled_ci95_low"], row["failure_pooled_ci95_high"] = (
                fp["rate"], *(fp["ci95"] or [None, None]))
        if chart in ("completion", "points"):
            _ci(row, "completion_step", pt["completion_step"])
            row["completed_mean"] = pt["completed"]["mean"]
        if chart == "points" and pt.get("potential"):
            row["potential_value"] = pt["potential"].get("value")
            row["potential_method"] = pt["potential"].get("method")
        if chart == "points" and pt.get("planner"):
            row["planner_method"] = pt["planner"].get("method")
        rows.append(row)
    columns: list[str] = []
    for r in rows:
        columns.extend(k for k in r if k not in columns)
    return columns or ["point", *dims], rows


