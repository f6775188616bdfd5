"""A `sweep` job: core.experiments.sweep's plan of points x seeds, trained stacked and evaluated like a study's units.

The training and evaluation are run_units' (or the Ray driver's farm_units); the summary is
core.experiments.sweep's, computed from what storage holds (run_study.load_results), so a resumed job summarises
the same data. It is stored like a study's (ctx.save_study) and served by GET /api/sweeps/{job_id}.
"""

from __future__ import annotations

from core.experiments import sweep

from .context import JobContext
from .run_study import load_results
from .units import run_units


def job_plan(ctx: JobContext) -> sweep.SweepPlan:
    return sweep.plan(sweep.parse(ctx.job["plan"]["sweep"]))


def run(ctx: JobContext, units=run_units) -> dict:
    eval_ids = units(ctx)
    ctx.progress(0.999, phase="summarizing")
    results, runs = load_results(ctx, eval_ids)
    plan = job_plan(ctx)
    summary = {**plan.summary(results), "runs": runs}
    ctx.save_study("sweep", False, summary)
    return {"sweep": plan.name, "points": len(plan.points), "runs": len(runs)}
