"""A `potential` job: a team's potential (and the planner beside it) under an evaluation protocol, when that is
more than one request may compute (server.api.limits.check_request_potential: a bigger exact solve, the
heuristic beyond the solver's budget, more trials). POST /api/potential computes the same `estimate` in the
request within that bound; the job's `result` is exactly what the request would have answered."""

from __future__ import annotations

from core.evaluation.evaluate import EvalConfig, potential_report
from core.learning.config import TrainConfig, config_from_dict

from .context import JobContext
from .units import eval_from_dict


def estimate(cfg: TrainConfig, ec: EvalConfig) -> dict:
    """What GET/POST /api/potential return: the potential's fields and the summaries on the trials."""
    return {"preset": cfg.preset, "scenario": cfg.scenario.name, "team": cfg.team.name,
            "houses": cfg.scenario.houses, "agents": cfg.team.n, **potential_report(cfg.scenario, cfg.team, ec)}


def run(ctx: JobContext) -> dict:
    plan = ctx.job["plan"]
    cfg, ec = config_from_dict(plan["config"]), eval_from_dict(plan["eval"])
    ctx.progress(0.0, phase="solving and simulating")
    with ctx.interruptible():  # one long call with no safe point: a cancel interrupts it
        out = estimate(cfg, ec)
    ctx.progress(1.0)
    return out
