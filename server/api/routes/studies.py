"""GET /api/studies, /api/studies/{job_id}, and its summary / claims as CSV."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Path, Query, Request, Response

from ...csvout import csv_response
from .. import caching
from ..deps import StorageDep, job_of_kind
from ..errors import ApiError
from ..present import iso
from ..schemas.common import MAX_ID, ErrorPublic, IntIn
from ..schemas.meta import StudiesPublic, StudyPublic

router = APIRouter(prefix="/studies", tags=["studies"])
Id = Annotated[IntIn(1, MAX_ID), Path(description="the study job's id")]
ERRORS = {404: {"model": ErrorPublic}, 422: {"model": ErrorPublic}}
CACHED = {**ERRORS, **caching.NOT_MODIFIED}  # a finished study's answers have an ETag
SKIP = {"histogram", "curve", "team", "seed_means", "runs"}


@router.get("", response_model=StudiesPublic)
def list_studies(storage: StorageDep, limit: Annotated[IntIn(1, 1000), Query()] = 100,
                 offset: Annotated[IntIn(0, 10**9), Query()] = 0):
    items, total = storage.list_studies(limit, offset)
    return {"items": [{**s, "created_at": iso(s["created_at"]), "finished_at": iso(s["finished_at"])}
                      for s in items], "count": total}


def _study(storage, job_id: int) -> tuple[dict, dict | None]:
    return job_of_kind(storage, job_id, "study"), storage.get_study(job_id)


@router.get("/{job_id}", response_model=StudyPublic, responses=CACHED)
def get_study(storage: StorageDep, job_id: Id, request: Request, response: Response):
    """The study's results once its job succeeded: per-variant statistics, curves, histograms and claims.
    A finished job's answer has an ETag (304 when it is unchanged)."""
    job = job_of_kind(storage, job_id, "study")
    tag = caching.job_tag(request, job)
    caching.check(request, tag, response)
    st = storage.get_study(job_id)
    req = job["request"]
    return {"job_id": job_id, "name": st["name"] if st else (req.get("study") or req.get("name") or "custom"),
            "quick": st["quick"] if st else bool(req.get("quick", False)), "status": job["status"],
            "progress": job["progress"], "results": st["results"] if st else None}


def _flat(d: dict) -> dict:
    out = {}
    for k, v in d.items():
        if k in SKIP or isinstance(v, dict):
            continue
        if isinstance(v, list):
            if len(v) == 2 and all(isinstance(x, int | float) or x is None for x in v):
                out[f"{k}_low"], out[f"{k}_high"] = v
            continue
        out[k] = v
    return out


def _results(storage, job_id: int) -> tuple[dict, dict]:
    job, st = _study(storage, job_id)
    if st is None:
        raise ApiError(404, f"study {job_id} has no results yet (job {job['status']})", "job_id")
    return job, st


@router.get("/{job_id}/summary.csv", responses=CACHED, response_class=Response)
def study_summary_csv(storage: StorageDep, job_id: Id, request: Request):
    """One row per study and variant: its x value, mean score with 95% CI, std, failure rate with CI,
    completion step, seeds and trials."""
    tag = caching.job_tag(request, job_of_kind(storage, job_id, "study"))
    caching.check(request, tag)
    _, st = _results(storage, job_id)
    rows = []
    for name, study in st["results"].get("studies", {}).items():
        for v in study.get("variants", []):
            rows.append({"study": name, **_flat(v)})
    cols: list[str] = []
    for r in rows:
        cols.extend(k for k in r if k not in cols)
    return caching.mark(csv_response(rows, f"htlab-study-{st['name']}-job{job_id}-summary.csv",
                                     cols or ["study", "label"]), tag)


@router.get("/{job_id}/claims.csv", responses=CACHED, response_class=Response)
def study_claims_csv(storage: StorageDep, job_id: Id, request: Request):
    """One row per claim of the paper: id, statement, metric, the three-valued verdict, whether
    the point estimates agree, and a note."""
    tag = caching.job_tag(request, job_of_kind(storage, job_id, "study"))
    caching.check(request, tag)
    _, st = _results(storage, job_id)
    rows = [{"id": c.get("id"), "statement": c.get("statement"), "metric": c.get("metric"),
             "verdict": c.get("verdict"), "agrees": c.get("agrees"), "note": c.get("note")}
            for c in st["results"].get("claims", [])]
    return caching.mark(csv_response(rows, f"htlab-study-{st['name']}-job{job_id}-claims.csv",
                                     ["id", "statement", "metric", "verdict", "agrees", "note"]), tag)
