"""Planning a sweep job (called from server/api/submit.py): the body -> core.sweep spec -> runs and units.

The spec is checked by core.sweep.parse (a SpecError is a 422 naming the field); each point's config
by the server's work limits. The job's plan stores the normalised spec (SweepSpec.to_dict: the base
config in full, not a preset name), so the job re-plans exactly what was submitted.
"""

from __future__ import annotations

from core import sweep
from core.specs import SpecError
from storage import Storage

from ..jobs.units import eval_to_dict
from ..settings import Settings
from . import limits
from .errors import ApiError
from .schemas.specs import MAX_EPISODES
from .schemas.sweeps import SweepJobCreate


def plan_sweep(body: SweepJobCreate) -> tuple[sweep.SweepSpec, sweep.SweepPlan]:
    try:
        spec = sweep.parse(body.spec())
        return spec, sweep.plan(spec)
    except SpecError as e:
        raise ApiError.from_spec(e) from None


def submit_sweep(storage: Storage, settings: Settings, body: SweepJobCreate, run_record) -> dict:
    """`run_record(cfg, label, tags)` is submit.py's row of a new run."""
    spec, plan = plan_sweep(body)
    runs_new, units, index = [], [], {}
    try:
        for g in plan.groups:
            idx = []
            for label, cfg in zip(g.labels, g.configs, strict=True):
                if cfg.episodes > MAX_EPISODES:
                    raise SpecError("episodes", f"must be at most {MAX_EPISODES} per run, got {cfg.episodes}")
                limits.check_config(cfg)
                index[label] = len(runs_new)
                idx.append(len(runs_new))
                runs_new.append(run_record(cfg, label, body.tags))
            ec = g.eval.validate(g.configs[0].scenario)
            limits.check_eval(ec, g.configs[0].scenario, g.configs[0].team.n, len(g.configs))
            units.append({"runs": idx, "eval": eval_to_dict(ec)})
        total = sum(r["episodes_total"] for r in runs_new)
        limits.check_episodes(total, "vary")
    except SpecError as e:
        raise ApiError.from_spec(e) from None
    job_plan = {"sweep": spec.to_dict(), "units": units, "checkpoint_every": body.checkpoint_every}
    return storage.create_job("sweep", body.model_dump(exclude_none=True), plan=job_plan, runs_new=runs_new,
                              episodes_total=total, max_attempts=settings.max_attempts)
