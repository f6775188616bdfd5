"""POST /api/searches/preview, GET /api/searches/{job_id} and its tables as CSV.

A search is submitted as a job (POST /api/jobs, kind "search"); its summary (core.experiments.search.results) is
stored like a study's, keyed by the job id.
"""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Path, Request, Response

from ... import search_csv
from ...csvout import csv_response
from .. import caching
from ..deps import StorageDep, job_of_kind
from ..errors import ApiError
from ..schemas.common import MAX_ID, ErrorPublic, IntIn
from ..schemas.search import SearchPreviewIn, SearchPreviewPublic, SearchPublic
from ..submit_search import preview, read_space

router = APIRouter(prefix="/searches", tags=["searches"])
Id = Annotated[IntIn(1, MAX_ID), Path(description="the search job's id")]
ERRORS = {404: {"model": ErrorPublic}, 422: {"model": ErrorPublic}}
CACHED = {**ERRORS, **caching.NOT_MODIFIED}  # a finished search's answers have an ETag


@router.post("/preview", response_model=SearchPreviewPublic, responses={422: {"model": ErrorPublic}})
def search_preview(body: SearchPreviewIn):
    """What a search job with this body would do: how many compositions are admissible (counted, not
    solved), whether they are enumerated or sampled, the potential's method, the rungs of stage two."""
    return preview(read_space(body))



@router.get("/{job_id}", response_model=SearchPublic, responses=CACHED)
def get_search(storage: StorageDep, job_id: Id, request: Request, response: Response):
    """The search's job state, and once it succeeded its results: `ranked` (every composition by potential,
    with the learned score of those trained), `scatter` (learned score vs potential, Spearman), `pareto`.
    A finished job's answer has an ETag (304 when it is unchanged)."""
    job = job_of_kind(storage, job_id, "search")
    tag = caching.job_tag(request, job)
    caching.check(request, tag, response)
    st = storage.get_study(job_id)
    return {"job_id": job_id, "status": job["status"], "progress": job["progress"], "phase": job["phase"],
            "request": job["request"], "results": st["results"] if st else None}


def _results(storage, job_id: int) -> dict:
    job = job_of_kind(storage, job_id, "search")
    st = storage.get_study(job_id)
    if st is None:
        raise ApiError(404, f"search {job_id} has no results yet (job {job['status']})", "job_id")
    return st["results"]


def _csv(storage, job_id: int, name: str, request: Request):
    tag = caching.job_tag(request, job_of_kind(storage, job_id, "search"))
    caching.check(request, tag)
    rows_of, cols = search_csv.TABLES[name]
    return caching.mark(csv_response(rows_of(_results(storage, job_id)), f"htlab-search-job{job_id}-{name}.csv",
                                     cols), tag)


@router.get("/{job_id}/ranked.csv", responses=CACHED, response_class=Response)
def ranked_csv(storage: StorageDep, job_id: Id, request: Request):
    """Every composition ranked by potential: its agents (fire/rescue/sensing/comm), potential and method,
    cost, whether it was trained (selected top / random, the rung reached) and its learned score (95% CI
    across seeds) and failure rate at the last rung it reached."""
    return _csv(storage, job_id, "ranked", request)


@router.get("/{job_id}/scatter.csv", responses=CACHED, response_class=Response)
def scatter_csv(storage: StorageDep, job_id: Id, request: Request):
    """Learned score vs potential of every trained composition at rung 0 (the budget they all had), with
    Spearman's rank correlation."""
    return _csv(storage, job_id, "scatter", request)


@router.get("/{job_id}/pareto.csv", responses=CACHED, response_class=Response)
def pareto_csv(storage: StorageDep, job_id: Id, request: Request):
    """Learned score, failure rate and cost of every trained composition at rung 0, and whether it is on the
    Pareto front (no other has a score as high, a failure rate and a cost as low, and one strictly better)."""
    return _csv(storage, job_id, "pareto", request)
