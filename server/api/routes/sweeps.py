"""GET /api/sweeps/{job_id} (a sweep job's summary) and GET /api/sweeps/{job_id}/{chart}.csv (each chart's numbers)."""

from __future__ import annotations

from typing import Annotated, Literal

from fastapi import APIRouter, Path, Request, Response

from core.experiments import sweep

from ...csvout import csv_response
from .. import caching
from ..deps import StorageDep, job_of_kind
from ..errors import ApiError
from ..schemas.common import MAX_ID, ErrorPublic, IntIn
from ..schemas.sweeps import SweepPublic

router = APIRouter(prefix="/sweeps", tags=["sweeps"])
Id = Annotated[IntIn(1, MAX_ID), Path(description="the sweep job's id")]
Chart = Annotated[Literal[sweep.CHARTS], Path(description="score (and the baselines, potential), failure, completion, "
                                                          "curves (learning curve bands), points (every column)")]
ERRORS = {404: {"model": ErrorPublic}, 422: {"model": ErrorPublic}}
CACHED = {**ERRORS, **caching.NOT_MODIFIED}  # a finished sweep's answers have an ETag



@router.get("/{job_id}", response_model=SweepPublic, responses=CACHED)
def get_sweep(storage: StorageDep, job_id: Id, request: Request, response: Response):
    """The sweep's summary once its job succeeded (null before): per point the score, failure rate, completion
    step and potential fraction with 95% CIs across seeds, the baselines and potential beside it, learning curve
    bands, and the grid of a two-field sweep. A finished job's answer has an ETag (304 when it is unchanged)."""
    job = job_of_kind(storage, job_id, "sweep")
    tag = caching.job_tag(request, job)
    caching.check(request, tag, response)
    st = storage.get_study(job_id)
    req = job["request"]
    return {"job_id": job_id, "name": req.get("name") or "sweep", "status": job["status"], "progress": job["progress"],
            "runs": len(job["run_ids"]), "request": req, "results": st["results"] if st else None}


@router.get("/{job_id}/{chart}.csv", responses=CACHED, response_class=Response)
def sweep_csv(storage: StorageDep, job_id: Id, chart: Chart, request: Request):
    """One chart's numbers as CSV: one row per point (per point and episode for curves)."""
    job = job_of_kind(storage, job_id, "sweep")
    tag = caching.job_tag(request, job)
    caching.check(request, tag)
    st = storage.get_study(job_id)
    if st is None:
        raise ApiError(404, f"sweep {job_id} has no results yet (job {job['status']})", "job_id")
    columns, rows = sweep.chart_rows(st["results"], chart)
    return caching.mark(csv_response(rows, f"htlab-sweep-job{job_id}-{chart}.csv", columns), tag)
