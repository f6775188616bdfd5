"""GET /api/potential?preset=NAME[&heavy=true&horizon=H&trials=N], POST /api/potential {a potential job's body}.

The team's potential (core.potential.exact): the exact centralised full-information optimum under the
evaluation protocol, simulated on its trials beside random; what `htlab potential --json` prints and what a
`potential` job's result holds. Computed in the request only within server.api.limits' request bound (the
exact solve's work at most REQUEST_WORK, at most REQUEST_TRIALS trials): beyond it, or beyond the solver's
budget (the heuristic), a 422 names the field and carries `as_job: "potential"`, the job kind that computes it.
Exact solutions are cached in-process.
"""

from __future__ import annotations

from typing import Annotated, Literal

from fastapi import APIRouter, Body, Query

from core.spec.presets import PRESETS

from ...jobs.run_potential import estimate
from ..errors import ApiError
from ..limits import REQUEST_TRIALS, REQUEST_WORK, check_request_potential
from ..schemas.bounds import BOUNDS
from ..schemas.common import Bool, ErrorPublic, IntIn
from ..schemas.jobs import TrainSpec
from ..schemas.potential import DEFAULT_TRIALS, PotentialCreate, PotentialPublic
from ..schemas.specs import EvaluationIn, field_type
from ..submit import build_eval, build_train_config

router = APIRouter(tags=["potential"])
ERRORS = {422: {"model": ErrorPublic}}
PresetParam = Annotated[Literal[tuple(PRESETS)], Query(description="a preset name (GET /api/presets)")]
BOUND = (f"Computed in the request only when the exact solve's work (states x contractions x horizon) is at "
         f"most {REQUEST_WORK:.0e}, about a second: every team of up to 4 agents on 3 houses. Beyond it, or "
         f"beyond the solver's budget (a heuristic then stands in), a 422 names the field (config.team.agents "
         f"or config.scenario.houses; `preset` for GET) and says `as_job: \"potential\"`: POST the same body "
         f"to /api/jobs with that kind, and its `result` is this answer.")


@router.get("/potential", response_model=PotentialPublic, responses=ERRORS, description=BOUND)
def potential_of_preset(
        preset: PresetParam,
        heavy: Annotated[Bool, Query(description="heavy initial demands (>= 3)")] = False,
        horizon: Annotated[field_type(BOUNDS["scenario"]["horizon"]) | None, Query()] = None,
        trials: Annotated[IntIn(1, REQUEST_TRIALS), Query(description="simulated trials")] = DEFAULT_TRIALS):
    """A preset's potential under its evaluation protocol."""
    cfg = build_train_config(TrainSpec(preset=preset, horizon=horizon))
    ec = build_eval(EvaluationIn(trials=trials, heavy=heavy), cfg, prefix="")
    try:
        check_request_potential(cfg, ec)
    except ApiError as e:  # a preset's size is its name's: the field to change is `preset`
        raise ApiError(422, "preset" + e.detail[len(e.field):], "preset", as_job=e.as_job) from None
    return estimate(cfg, ec)


@router.post("/potential", response_model=PotentialPublic, responses=ERRORS, description=BOUND)
def potential_of_config(body: Annotated[PotentialCreate, Body()]):
    """The potential of a team and scenario (a potential job's body, or a train job's: its training fields
    are ignored) under its `evaluation` protocol (at most REQUEST_TRIALS trials in a request)."""
    cfg = build_train_config(body)
    ev = body.evaluation or EvaluationIn(trials=DEFAULT_TRIALS)
    if body.heavy:
        ev = ev.model_copy(update={"heavy": True})
    ec = build_eval(ev, cfg, prefix="evaluation")
    check_request_potential(cfg, ec)
    return estimate(cfg, ec)
