"""GET /api/runs/{run_id}/episode: one evaluation trial of a run, step by step (the replay view).

The trial is trial N of the run's evaluation protocol (its latest evaluation, or `eval_id`), so the
same initial state and draws as that trial's row in the evaluation; every policy replays the same
trial. `team` needs the run's checkpoint (its trained networks); the baselines, `optimum` (knows the state)
and `planner` (knows the model, decides from each agent's own belief) do not.
"""

from __future__ import annotations

from typing import Annotated, Literal

from fastapi import APIRouter, Path, Query

from core.evaluation.evaluate import EvalConfig
from core.evaluation.replay import REPLAY_POLICIES
from core.learning.config import config_from_dict
from core.spec.specs import SpecError

from ...jobs.units import eval_from_dict
from ..deps import SettingsDep, StorageDep, found
from ..errors import ApiError
from ..limits import check_request_replay
from ..schemas.common import MAX_ID, ErrorPublic, IntIn
from ..schemas.episodes import EpisodePublic

router = APIRouter(prefix="/runs", tags=["runs"])
Id = Annotated[IntIn(1, MAX_ID), Path(description="run id")]
ERRORS = {404: {"model": ErrorPublic}, 409: {"model": ErrorPublic}, 422: {"model": ErrorPublic}}
PolicyName = Literal[REPLAY_POLICIES]


def _protocol(storage, run_id: int, eval_id: int | None) -> EvalConfig:
    ev = storage.evaluation(run_id, eval_id, with_trials=False)
    if ev is None:
        if eval_id is not None:
            raise ApiError(404, f"eval_id: evaluation {eval_id} of run {run_id} not found", "eval_id")
        raise ApiError(409, f"run {run_id} has no evaluation yet: evaluate it first", "run_id")
    return eval_from_dict(ev["protocol"])


@router.get("/{run_id}/episode", response_model=EpisodePublic, responses=ERRORS)
def episode(storage: StorageDep, settings: SettingsDep, run_id: Id,
            trial: Annotated[IntIn(0, 99_999), Query(description="trial index of the evaluation, 0..trials-1")] = 0,
            policy: Annotated[PolicyName, Query(description="who acts: the trained team or a baseline")] = "team",
            eval_id: Annotated[IntIn(1, MAX_ID) | None, Query(description="default: the latest")] = None):
    from core.evaluation.replay import replay, setup
    from core.learning import checkpoint

    cfg = config_from_dict(found(storage.get_run(run_id), "run", run_id)["config"])
    ec = _protocol(storage, run_id, eval_id)
    check_request_replay(cfg, ec, policy)
    net = None
    if policy == "team":
        d = settings.files.dir(run_id)
        if not checkpoint.has_checkpoint(d):
            raise ApiError(409, f"run {run_id} has no trained networks on disk (policy=team needs them)", "policy")
        _, net = checkpoint.load_team(d)
    try:
        return replay(setup(cfg.scenario, cfg.team, ec, trial, policy, net))
    except SpecError as e:
        raise ApiError(422, str(e), e.field) from None
