"""A `study` job: one of the paper's studies (core.studies) or a custom list of configs.

Units train stacked and are evaluated under the study's protocol; the summary
is computed from what storage holds (so a resumed job summarises the same
data), by `core.studies.summarize` for a named study, by `custom_summary` for
a config list.
"""

from __future__ import annotations

import numpy as np

from core.evaluation import summarize as trial_summary

from .context import JobContext
from .units import run_units, trial_results


def load_results(ctx: JobContext, eval_ids: dict[int, int]) -> tuple[dict[str, dict], list[dict]]:
    results, runs = {}, []
    for rid in ctx.job["run_ids"]:
        run = ctx.run(rid)
        trials = ctx.load_trials(eval_ids[rid])
        results[run["label"]] = {"curve": ctx.load_curve(rid), "trials": trial_results(trials["team"])}
        runs.append({"run_id": rid, "label": run["label"], "seed": run["seed"]})
    return results, runs


def run(ctx: JobContext, units=run_units) -> dict:
    """`units(ctx) -> {run_id: eval_id}` trains and evaluates the plan's units: in this process by default,
    farmed out as Ray tasks by the ray executor (server/executors/ray.py); the summary is the same code."""
    plan = ctx.job["plan"]
    eval_ids = units(ctx)
    ctx.progress(0.999, phase="summarizing")
    results, runs = load_results(ctx, eval_ids)
    if plan.get("study"):
        from core import studies

        name, quick = plan["study"], bool(plan.get("quick", True))
        sp = studies.plan(name, quick, **plan.get("plan_kw", {}))
        summary = studies.summarize(name, sp, results)
    else:
        name, quick = plan.get("name") or "custom", False
        summary = custom_summary(name, results, plan.get("variants", {}))
    summary = {**summary, "runs": runs}
    ctx.save_study(name, quick, summary)
    return {"study": name}


def custom_summary(name: str, results: dict[str, dict], variants: dict[str, str]) -> dict:
    """Per-variant statistics of a config-list study; runs sharing a variant are its seeds."""
    by_variant: dict[str, list[str]] = {}
    for label in results:
        by_variant.setdefault(variants.get(label, label), []).append(label)
    rows = []
    for v, labels in by_variant.items():
        tr = [results[lab]["trials"] for lab in labels]
        s = trial_summary(np.concatenate([t.score for t in tr]), np.concatenate([t.completion_step for t in tr]),
                          np.concatenate([t.failed for t in tr]))
        last = [float(np.mean([r["system_score"] for r in results[lab]["curve"][-20:]])) for lab in labels]
        rows.append({"label": v, "x": v, **s, "seeds": len(labels), "runs": labels,
                     "score_last20": float(np.mean(last))})
    study = {"name": name, "title": f"custom study {name}", "x_label": "variant", "variants": rows}
    return {"studies": {name: study}, "claims": []}
