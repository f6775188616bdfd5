"""GET /api/sweeps/{job_id} (a sweep job's summary) and GET /api/sweeps/{job_id}/{chart}.csv (each chart's numbers)."""

from __future__ import annotations

from typing import Annotated, Literal

from fastapi import APIRouter, Path, Response

from core.experiments import sweep

from ...csvout import csv_response
from ..deps import StorageDep, job_of_kind
from ..errors import ApiError
from ..schemas.common import MAX_ID, ErrorPublic, IntIn
from ..schemas.sweeps import SweepPublic

router = APIRouter(prefix="/sweeps", tags=["sweeps"])
Id = Annotated[IntIn(1, MAX_ID), Path(description="the sweep job's id")]
Chart = Annotated[Literal[sweep.CHARTS], Path(description="score (and the baselines, potential), failure, completion, "
                                                          "curves (learning curve bands), points (every column)")]
ERRORS = {404: {"model": ErrorPublic}, 422: {"model": ErrorPublic}}



@router.get("/{job_id}", response_model=SweepPublic, responses=ERRORS)
def get_sweep(storage: StorageDep, job_id: Id):
    """The sweep's summary once its job succeeded (null before): per point the score, failure rate, completion
    step and potential fraction with 95% CIs across seeds, the baselines and potential beside it, learning curve
    bands, and the grid of a two-field sweep."""
    job = job_of_kind(storage, job_id, "sweep")
    st = storage.get_study(job_id)
    req = job["request"]
    return {"job_id": job_id, "name": req.get("name") or "sweep", "status": job["status"], "progress": job["progress"],
            "runs": len(job["run_ids"]), "request": req, "results": st["results"] if st else None}


@router.get("/{job_id}/{chart}.csv", responses=ERRORS, response_class=Response)
def sweep_csv(storage: StorageDep, job_id: Id, chart: Chart):
    """One chart's numbers as CSV: one row per point (per point and episode for curves)."""
    job = job_of_kind(storage, job_id, "sweep")
    st = storage.get_study(job_id)
    if st is None:
        raise ApiError(404, f"sweep {job_id} has no results yet (job {job['status']})", "job_id")
    columns, rows = sweep.chart_rows(st["results"], chart)
    return csv_response(rows, f"htlab-sweep-job{job_id}-{chart}.csv", columns)
