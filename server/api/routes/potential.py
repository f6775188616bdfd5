"""GET /api/potential?preset=NAME[&heavy=true&horizon=H], POST /api/potential {train job body}.

The team's potential (core.potential.exact): the exact centralised full-information optimum under the
evaluation protocol, or beyond the solver's budget the labelled look-ahead heuristic; what
`htlab potential --json` prints. Computed in the request (exact solutions are cached in-process).
"""

from __future__ import annotations

from typing import Annotated, Literal

from fastapi import APIRouter, Query

from core.evaluation.evaluate import potential_report
from core.spec.presets import PRESETS

from ..errors import ApiError
from ..schemas.bounds import BOUNDS
from ..schemas.common import Bool, ErrorPublic, IntIn
from ..schemas.jobs import TrainSpec
from ..schemas.potential import PotentialCreate, PotentialPublic
from ..schemas.specs import EvaluationIn, field_type
from ..submit import build_eval, build_train_config

router = APIRouter(tags=["potential"])
ERRORS = {422: {"model": ErrorPublic}}
DEFAULT_TRIALS = 500
# The potential is simulated in the request: the heuristic's look-ahead costs ~4 ms a trial on the 8-house
# presets, so 100 000 trials (MAX_TRIALS) held a request for minutes. More trials: evaluate a run (a job).
MAX_REQUEST_TRIALS = 1000
PresetParam = Annotated[Literal[tuple(PRESETS)], Query(description="a preset name (GET /api/presets)")]


def _compute(cfg, ec) -> dict:
    return {"preset": cfg.preset, "scenario": cfg.scenario.name, "team": cfg.team.name,
            "houses": cfg.scenario.houses, "agents": cfg.team.n, **potential_report(cfg.scenario, cfg.team, ec)}


@router.get("/potential", response_model=PotentialPublic, responses=ERRORS)
def potential_of_preset(
        preset: PresetParam,
        heavy: Annotated[Bool, Query(description="heavy initial demands (>= 3)")] = False,
        horizon: Annotated[field_type(BOUNDS["scenario"]["horizon"]) | None, Query()] = None,
        trials: Annotated[IntIn(1, MAX_REQUEST_TRIALS), Query(description="simulated trials")] = DEFAULT_TRIALS):
    """A preset's potential under its evaluation protocol."""
    cfg = build_train_config(TrainSpec(preset=preset, horizon=horizon))
    ec = build_eval(EvaluationIn(trials=trials, heavy=heavy), cfg, prefix="")
    return _compute(cfg, ec)


@router.post("/potential", response_model=PotentialPublic, responses=ERRORS)
def potential_of_config(body: PotentialCreate):
    """The potential of a train job's team and scenario, under its `evaluation` protocol
    (`evaluation.trials` at most 1000: the trials are simulated in the request)."""
    cfg = build_train_config(body)
    ev = body.evaluation or EvaluationIn(trials=DEFAULT_TRIALS)
    if ev.trials is not None and ev.trials > MAX_REQUEST_TRIALS:
        raise ApiError(422, f"evaluation.trials: must be at most {MAX_REQUEST_TRIALS} for the potential (simulated "
                       f"in the request), got {ev.trials}", "evaluation.trials")
    if body.heavy:
        ev = ev.model_copy(update={"heavy": True})
    return _compute(cfg, build_eval(ev, cfg, prefix="evaluation"))
