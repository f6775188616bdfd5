"""POST /api/jobs, GET /api/jobs, GET /api/jobs/{id}, POST /api/jobs/{id}/cancel."""

from __future__ import annotations

from typing import Annotated, Literal

from fastapi import APIRouter, Body, Path, Query

from storage import STATUSES, JobKind

from ..deps import SettingsDep, StorageDep, found
from ..errors import ApiError
from ..present import job_public
from ..schemas.common import MAX_ID, ErrorPublic, IntIn, list_pattern
from ..schemas.jobs import JobCreate, JobPublic, JobsPublic
from ..submit import submit

router = APIRouter(prefix="/jobs", tags=["jobs"])
Id = Annotated[IntIn(1, MAX_ID), Path(description="job id")]
STATUS_TEXT = f"one or more of {', '.join(STATUSES)}, comma-separated"
# Optional query parameters are typed without null (`= None` is "absent"): a query string cannot say null.
StatusParam = Annotated[str, Query(max_length=64, pattern=list_pattern("|".join(STATUSES), text=STATUS_TEXT),
                                   description=STATUS_TEXT)]
ERRORS = {404: {"model": ErrorPublic}, 409: {"model": ErrorPublic}, 422: {"model": ErrorPublic}}

EXAMPLES = {
    "train a preset": {"value": {"kind": "train", "preset": "fig4-nh1", "episodes": 50, "seed": 0}},
    "train a config": {"value": {"kind": "train", "config": {
        "scenario": {"houses": 3}, "team": {"agents": [{"fire": 2, "rescue": 2}, {"fire": 3, "rescue": 1}]},
        "episodes": 200}}},
    "evaluate a run": {"value": {"kind": "evaluate", "run_id": 7, "trials": 2000}},
    "a paper study": {"value": {"kind": "study", "study": "fig4a", "quick": True}},
    "a custom study": {"value": {"kind": "study", "name": "two-teams", "configs": [
        {"preset": "fig4-nh0", "seed": 0, "episodes": 200}, {"preset": "fig4-nh1", "seed": 0, "episodes": 200}]}},
}


def parse_statuses(status: str | None) -> list[str] | None:
    if not status:
        return None
    out = [s.strip() for s in status.split(",") if s.strip()]
    bad = [s for s in out if s not in STATUSES]
    if bad:
        raise ApiError(422, f"status: must be among {', '.join(STATUSES)}, got {bad[0]!r}", "status")
    return out


@router.post("", status_code=201, response_model=JobPublic, responses=ERRORS)
def create_job(storage: StorageDep, settings: SettingsDep,
               body: Annotated[JobCreate, Body(openapi_examples=EXAMPLES)]):
    """Queue a job. It runs in a worker process; poll GET /api/jobs/{id} for progress."""
    return job_public(submit(storage, settings, body))


@router.get("", response_model=JobsPublic, responses=ERRORS)
def list_jobs(storage: StorageDep,
              status: StatusParam = None,
              kind: JobKind = None,
              after_id: Annotated[IntIn(0, MAX_ID), Query(description="only jobs with a larger id")] = None,
              limit: Annotated[IntIn(1, 1000), Query()] = 100,
              offset: Annotated[IntIn(0, 10**9), Query()] = 0,
              order: Literal["asc", "desc"] = "desc"):
    items, total = storage.list_jobs(status=parse_statuses(status), kind=kind, after_id=after_id, limit=limit,
                                     offset=offset, ascending=order == "asc")
    return {"items": [job_public(j) for j in items], "count": total}


@router.get("/{job_id}", response_model=JobPublic, responses=ERRORS)
def get_job(storage: StorageDep, job_id: Id):
    return job_public(found(storage.get_job(job_id), "job", job_id))


@router.post("/{job_id}/cancel", response_model=JobPublic, responses=ERRORS)
def cancel_job(storage: StorageDep, job_id: Id):
    """A queued job is cancelled at once; a running one stops within seconds (poll its status).
    Cancelling a finished job changes nothing."""
    return job_public(found(storage.request_cancel(job_id), "job", job_id))
