"""Compare's statistics, computed here once so the browser only draws them.

Runs whose configs are identical apart from the seed are the seeds of one design and form a
group (or one group per run, `grouped=False`). Per group and metric the curve is the run's own
rolling mean with its rolling std (one run), or the across-seed mean and sample std of the
runs' rolling means (several). The summary pools the trials of each run's latest evaluation:
t-intervals of the mean score and first completion step, the Wilson interval of the failure rate,
and the t-interval of the per-seed mean scores beside it.
"""

from __future__ import annotations

import hashlib
import json
import math
import re

import numpy as np

from core import stats

METRICS = ("system_score", "belief_reward")
SEED_SUFFIX = re.compile(r"/s\d+$")


def design_key(config: dict) -> str:
    """The same for configs that differ only in their seed."""
    text = json.dumps({k: v for k, v in config.items() if k != "seed"}, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def group_runs(runs: list[dict], grouped: bool = True) -> list[dict]:
    """[{key, label, runs}] in the order of each group's first run."""
    groups: dict[str, dict] = {}
    for r in runs:
        key = design_key(r["config"]) if grouped else f"run-{r['id']}"
        groups.setdefault(key, {"key": key, "runs": []})["runs"].append(r)
    for g in groups.values():
        rs = g["runs"]
        if len(rs) > 1:
            first = SEED_SUFFIX.sub("", rs[0]["label"] or rs[0]["preset"] or "run")
            g["label"] = f"{first} ({len(rs)} seeds)"
        else:
            g["label"] = f"#{rs[0]['id']} {rs[0]['label'] or ''}".strip()
    return list(groups.values())


def _arr(values: list) -> np.ndarray:
    return np.array([math.nan if v is None else v for v in values], dtype=float)


def _json(a: np.ndarray) -> list[float | None]:
    return [float(v) if math.isfinite(v) else None for v in a.tolist()]


def group_curve(cols: dict[int, dict[str, list]], run_ids: list[int], metric: str, length: int) -> dict:
    """On compare's episode axis: raw_mean (raw values averaged over the seeds), mean and std (the band)
    and n (runs with a point there)."""
    if not run_ids:
        empty = [None] * length
        return {"raw_mean": empty, "mean": empty, "std": empty, "n": [0] * length}
    raw = np.array([_arr(cols[r][metric]) for r in run_ids]).reshape(len(run_ids), length)
    if len(run_ids) == 1:
        c = cols[run_ids[0]]
        n = np.isfinite(raw[0]).astype(int)
        return {"raw_mean": _json(raw[0]), "mean": _json(_arr(c[f"{metric}_mean"])),
                "std": _json(_arr(c[f"{metric}_std"])), "n": n.tolist()}
    smooth = np.array([_arr(cols[r][f"{metric}_mean"]) for r in run_ids]).reshape(len(run_ids), length)
    m, s, n = stats.across_seeds(smooth)
    return {"raw_mean": _json(stats.across_seeds(raw)[0]), "mean": _json(m), "std": _json(s),
            "n": n.astype(int).tolist()}


def group_summary(runs: list[dict], trials: dict[int, list[dict]]) -> dict:
    """Pooled over the trials of the group's evaluated runs (`trials`: run id -> the team's trials)."""
    evaluated = [r["id"] for r in runs if trials.get(r["id"])]
    rows = [t for rid in evaluated for t in trials[rid]]
    score = np.array([t["score"] for t in rows], dtype=float)
    failed = np.array([bool(t["failed"]) for t in rows])
    steps = np.array([t["completion_step"] for t in rows if t["completion_step"] is not None], dtype=float)
    last20 = [r["summary"]["score_last20"] for r in runs if r["summary"].get("score_last20") is not None]
    seed_means = [float(np.mean([t["score"] for t in trials[rid]])) for rid in evaluated]
    return {
        "evaluated_runs": evaluated, "trials": len(rows),
        "score": stats.mean_summary(score), "failure": stats.proportion_summary(failed),
        "completion_step": stats.mean_summary(steps),
        "completed": (len(steps) / len(rows)) if rows else None,
        "seed_score": stats.mean_summary(seed_means),
        "training_score_last20": float(np.mean(last20)) if last20 else None,
    }


def compare_groups(runs: list[dict], cols: dict[int, dict[str, list]], length: int,
                   trials: dict[int, list[dict]], grouped: bool = True) -> list[dict]:
    out = []
    for g in group_runs(runs, grouped):
        ids = [r["id"] for r in g["runs"]]
        out.append({
            "key": g["key"], "label": g["label"], "run_ids": ids, "seeds": [r["seed"] for r in g["runs"]],
            "band": "rolling_std" if len(ids) == 1 else "across_seeds",
            "curves": {m: group_curve(cols, ids, m, length) for m in METRICS},
            "summary": group_summary(g["runs"], trials),
        })
    return out


SUMMARY_COLUMNS = ["group", "runs", "seeds", "trials", "mean_score", "ci95_low", "ci95_high", "failure_rate",
                   "failure_ci95_low", "failure_ci95_high", "completion_step_mean", "completion_ci95_low",
                   "completion_ci95_high", "seed_mean_score", "seed_ci95_low", "seed_ci95_high",
                   "training_score_last20", "potential_fractions", "optimum_means", "planner_fractions",
                   "planner_means"]


def _per_run(run_ids: list[int], evaluations: dict[int, dict], pick) -> str:
    """One value per evaluated run of a group (`pick`: its evaluation summary -> the value or None),
    space-separated in run order, as the Compare page shows them (a potential or planner fraction is each
    seed's own: never pooled across seeds)."""
    values = [pick((evaluations.get(rid) or {}).get("summary") or {}) for rid in run_ids]
    return " ".join(f"{float(v):.6g}" for v in values if v is not None)


def _team(key: str):
    return lambda summary: (summary.get("team") or {}).get(key)


def _baseline_mean(name: str):
    return lambda summary: ((summary.get("baselines") or {}).get(name) or {}).get("mean")


def summary_rows(groups: list[dict], evaluations: dict[int, dict] | None = None) -> list[dict]:
    """One CSV row per group: the summary table the Compare page shows (`evaluations`: run id -> its latest
    evaluation, for the potential and planner columns)."""
    evaluations = evaluations or {}

    def ci(d: dict, i: int):
        return d["ci95"][i] if d["ci95"] else None

    rows = []
    for g in groups:
        s = g["summary"]
        rows.append({
            "group": g["label"], "runs": " ".join(map(str, g["run_ids"])), "seeds": " ".join(map(str, g["seeds"])),
            "trials": s["trials"], "mean_score": s["score"]["mean"], "ci95_low": ci(s["score"], 0),
            "ci95_high": ci(s["score"], 1), "failure_rate": s["failure"]["rate"],
            "failure_ci95_low": ci(s["failure"], 0), "failure_ci95_high": ci(s["failure"], 1),
            "completion_step_mean": s["completion_step"]["mean"], "completion_ci95_low": ci(s["completion_step"], 0),
            "completion_ci95_high": ci(s["completion_step"], 1), "seed_mean_score": s["seed_score"]["mean"],
            "seed_ci95_low": ci(s["seed_score"], 0), "seed_ci95_high": ci(s["seed_score"], 1),
            "training_score_last20": s["training_score_last20"],
            "potential_fractions": _per_run(g["run_ids"], evaluations, _team("potential_fraction")),
            "optimum_means": _per_run(g["run_ids"], evaluations, _baseline_mean("optimum")),
            "planner_fractions": _per_run(g["run_ids"], evaluations, _team("planner_fraction")),
            "planner_means": _per_run(g["run_ids"], evaluations, _baseline_mean("planner")),
        })
    return rows
