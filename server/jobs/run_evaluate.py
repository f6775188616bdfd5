"""An `evaluate` job: a trained run's team under an evaluation protocol, beside the baselines."""

from __future__ import annotations

from core.learning import checkpoint

from .context import JobContext
from .units import Progress, eval_from_dict, evaluate_group


def run(ctx: JobContext) -> dict:
    plan = ctx.job["plan"]
    rid = int(plan["run_id"])
    d = ctx.run_dir(rid)
    if not checkpoint.has_checkpoint(d):
        raise FileNotFoundError(f"run {rid} has no checkpoint to evaluate (deleted or never trained)")
    cfg, net = checkpoint.load_team(d)
    ids = evaluate_group(ctx, [rid], [cfg], net, eval_from_dict(plan["eval"]), Progress(ctx, 0, 1))
    return {"eval_id": ids[rid]}
