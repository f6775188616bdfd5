"""FastAPI dependencies: the storage and settings the app was created with; the 404 of a row read by id."""

from __future__ import annotations

from typing import Annotated

from fastapi import Depends, Request

from storage import Storage

from ..settings import Settings
from .errors import ApiError


def get_storage(request: Request) -> Storage:
    return request.app.state.storage


def get_settings(request: Request) -> Settings:
    return request.app.state.settings


StorageDep = Annotated[Storage, Depends(get_storage)]
SettingsDep = Annotated[Settings, Depends(get_settings)]


def found(row: dict | None, what: str, row_id: int) -> dict:
    """`row` (read by id), or the API's 404 naming the field `<what>_id`."""
    if row is None:
        raise ApiError(404, f"{what} {row_id} not found", f"{what}_id")
    return row


def job_of_kind(storage: Storage, job_id: int, kind: str) -> dict:
    """The job `job_id` if it is of `kind` (a study, sweep or search is named by its job id), else the 404."""
    job = storage.get_job(job_id)
    if job is None or job["kind"] != kind:
        raise ApiError(404, f"{kind} {job_id} not found (a {kind} is named by its job id)", "job_id")
    return job
