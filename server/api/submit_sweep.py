"""Planning a sweep job (called from server/api/submit.py): the body -> core.experiments.sweep spec -> runs and units.

The spec is checked by core.experiments.sweep.parse (a SpecError is a 422 naming the field); each point's config
by the server's work limits. The job's plan stores the normalised spec (SweepSpec.to_dict: the base
config in full, not a preset name), so the job re-plans exactly what was submitted.
"""

from __future__ import annotations

from core.experiments import sweep
from core.spec.specs import SpecError
from storage import Storage

from ..settings import Settings
from .errors import ApiError
from .schemas.specs import MAX_EPISODES
from .schemas.sweeps import SweepJobCreate


def plan_sweep(body: SweepJobCreate) -> tuple[sweep.SweepSpec, sweep.SweepPlan]:
    try:
        spec = sweep.parse(body.spec())
        return spec, sweep.plan(spec)
    except SpecError as e:
        raise ApiError.from_spec(e) from None


def submit_sweep(storage: Storage, settings: Settings, body: SweepJobCreate, plan_units) -> dict:
    """`plan_units` is submit.py's: the plan's run rows and units, checked by the work limits."""
    spec, plan = plan_sweep(body)
    runs_new, units, total = plan_units(plan, body.tags, field="vary", max_episodes=MAX_EPISODES)
    job_plan = {"sweep": spec.to_dict(), "units": units, "checkpoint_every": body.checkpoint_every}
    return storage.create_job("sweep", body.model_dump(exclude_none=True), plan=job_plan, runs_new=runs_new,
                              episodes_total=total, max_attempts=settings.max_attempts)
