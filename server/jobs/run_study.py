"""A `study` job: one of the paper's studies (core.studies.catalog) or a custom list of configs.

Units train stacked and are evaluated under the study's protocol, beside the
baselines; the summary is core.experiments.pipeline's (a named study's plan brings its own
statistics and claims), computed from what storage holds, so a resumed job
summarises the same data and shows the same baselines (and potential) that
`htlab reproduce` shows.
"""

from __future__ import annotations

from core.experiments import pipeline
from core.learning.config import config_from_dict

from .context import JobContext
from .units import eval_from_dict, run_units, trial_results


def load_results(ctx: JobContext, eval_ids: dict[int, int]) -> tuple[dict[str, dict], list[dict]]:
    """{label: {"curve", "trials", "baselines", "report"}} as core.experiments.pipeline.run returns, from storage."""
    results, runs = {}, []
    for rid in ctx.job["run_ids"]:
        run = ctx.run(rid)
        ev = ctx.load_evaluation(rid, eval_ids[rid])
        trials = {name: trial_results(rows) for name, rows in ev["trials"].items()}
        results[run["label"]] = {"curve": ctx.load_curve(rid), "trials": trials.pop("team"), "baselines": trials,
                                 "report": ev["summary"]}
        runs.append({"run_id": rid, "label": run["label"], "seed": run["seed"]})
    return results, runs


def job_plan(ctx: JobContext) -> tuple[pipeline.Plan, bool]:
    """The job's pipeline plan (and whether it is quick): a named study re-planned as submitted, or the
    job's own configs, whose runs sharing a variant are its seeds."""
    plan = ctx.job["plan"]
    if plan.get("study"):
        from core.studies import robustness  # a named study, under its modelling variants if any

        quick = bool(plan.get("quick", True))
        return robustness.plan(plan["study"], quick, **plan.get("plan_kw", {})), quick
    runs = [ctx.run(rid) for rid in ctx.job["run_ids"]]
    labels = [r["label"] for r in runs]
    variants = plan.get("variants", {})
    unit = next((u for u in plan["units"] if u.get("eval")), None)
    return pipeline.make_plan(plan.get("name") or "custom", [config_from_dict(r["config"]) for r in runs],
                              eval_from_dict(unit["eval"]) if unit else None, labels=labels,
                              variants=[variants.get(lab, lab) for lab in labels]), False


def run(ctx: JobContext, units=run_units) -> dict:
    """`units(ctx) -> {run_id: eval_id}` trains and evaluates the plan's units: in this process by default,
    farmed out as Ray tasks by the ray executor (server/executors/ray/); the summary is the same code."""
    eval_ids = units(ctx)
    ctx.progress(0.999, phase="summarizing")
    results, runs = load_results(ctx, eval_ids)
    plan, quick = job_plan(ctx)
    summary = {**pipeline.summarize(plan, results), "runs": runs}
    ctx.save_study(plan.name, quick, summary)
    return {"study": plan.name}
