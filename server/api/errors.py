"""Every error is JSON `{"detail": "<field>: <what is allowed, what was given>", "field": "<field>"}`.

pydantic validation errors and core `SpecError`s become 422 naming the field;
HTTP errors keep their status; anything unexpected is a 500 with a JSON body
(and a log line), never an HTML page or a traceback.
"""

from __future__ import annotations

import logging
import re
import sqlite3
from typing import Any

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from starlette.exceptions import HTTPException as StarletteHTTPException

from core.spec.specs import SpecError
from storage import KINDS, StorageError

from .schemas.common import FORM_TAGS, PATTERN_TEXT

log = logging.getLogger("htlab.api")
SOURCES = ("body", "query", "path", "header", "cookie")
STORAGE_RETRY_AFTER = 10  # seconds, on a 503 from a database that is full, read-only or locked


class ApiError(Exception):
    """An error with a status, a one-line message and the field it is about."""

    def __init__(self, status: int, detail: str, field: str | None = None, headers: dict | None = None,
                 as_job: str | None = None):
        """as_job: a valid request beyond what a request computes; the job kind that computes it."""
        self.status, self.detail, self.field, self.headers, self.as_job = status, detail, field, headers, as_job
        super().__init__(detail)

    @classmethod
    def from_spec(cls, e: SpecError, prefix: str = "", strip: str = "") -> ApiError:
        field = e.field
        msg = str(e)[len(e.field) + 2:] if str(e).startswith(e.field + ": ") else str(e)
        if strip and (field == strip or field.startswith(strip + ".")):
            field = field[len(strip) + 1:]
        if prefix:
            field = f"{prefix}.{field}" if field else prefix
        return cls(422, f"{field}: {msg}", field)


def field_path(loc: tuple | list) -> str | None:
    parts = list(loc)
    if parts and parts[0] in SOURCES:
        parts.pop(0)
    parts = [p for p in parts if p not in FORM_TAGS]  # which form of a body was read (schemas/common.py)
    out = ""
    for p in parts:
        out += f"[{p}]" if isinstance(p, int) else (f".{p}" if out else str(p))
    return out or None


def _message(err: dict[str, Any]) -> tuple[str | None, str]:
    t, ctx, msg = err.get("type", ""), err.get("ctx") or {}, err.get("msg", "invalid")
    field = field_path(err.get("loc", ()))
    got = err.get("input")
    if t in ("int_range", "float_range", "bool_type"):
        return field, msg
    if t == "missing":
        return field, "required"
    if t == "extra_forbidden":
        return field, "unknown field"
    if t in ("literal_error", "enum"):
        return field, f"must be one of {ctx.get('expected', '?')}, got {got!r}"
    if t == "union_tag_invalid":
        return "kind", f"must be one of {', '.join(KINDS)}, got {ctx.get('tag')!r}"
    if t == "union_tag_not_found":
        return "kind", f"required: one of {', '.join(KINDS)}"
    if t in ("too_short", "too_long"):
        n = ctx.get("min_length") if t == "too_short" else ctx.get("max_length")
        bound = "at least" if t == "too_short" else "at most"
        return field, f"must have {bound} {n} item{'s' if n != 1 else ''}, got {ctx.get('actual_length')}"
    if t == "string_too_long":
        return field, f"must be at most {ctx.get('max_length')} characters"
    if t == "string_too_short":
        return field, f"must be at least {ctx.get('min_length')} characters"
    if t == "string_pattern_mismatch":
        text = PATTERN_TEXT.get(ctx.get("pattern"))
        return field, f"must be {text}, got {got!r}" if text else f"must match {ctx.get('pattern')}, got {got!r}"
    if t == "string_type":
        return field, f"must be a string, got {got!r}"
    if t in ("model_type", "model_attributes_type", "dict_type"):
        if field is None:
            return None, "request body must be a JSON object (Content-Type: application/json)"
        return field, "must be an object"
    if t == "list_type":
        return field, "must be a list"
    if t == "json_invalid":
        return None, f"request body is not valid JSON ({ctx.get('error', 'parse error')})"
    if t == "value_error":
        msg = msg.removeprefix("Value error, ")
        m = re.match(r"^([A-Za-z_][\w.\[\]]*): (.*)$", msg)
        if m:
            sub = m.group(1)
            return (f"{field}.{sub}" if field else sub), m.group(2)
    return field, msg


def validation_error(errors: list[dict]) -> tuple[str, str | None]:
    field, msg = _message(errors[0]) if errors else (None, "invalid request")
    detail = f"{field}: {msg}" if field else msg
    if len(errors) > 1:
        detail += f" (and {len(errors) - 1} more)"
    return detail, field


CONTROL = re.compile(r"[\x00-\x1f\x7f]")


def one_line(text: str | None) -> str | None:
    """Control characters (a newline in an unknown key, ...) escaped: every detail stays one line."""
    return None if text is None else CONTROL.sub(lambda m: repr(m.group())[1:-1], text)


def _json(status: int, detail: str, field: str | None, headers: dict | None = None,
          as_job: str | None = None) -> JSONResponse:
    body = {"detail": one_line(detail), "field": one_line(field)}
    if as_job:
        body["as_job"] = as_job
    return JSONResponse(body, status_code=status, headers=headers)


def install(app: FastAPI) -> None:
    @app.exception_handler(RequestValidationError)
    async def _validation(request: Request, exc: RequestValidationError):
        detail, field = validation_error(list(exc.errors()))
        return _json(422, detail, field)

    @app.exception_handler(ApiError)
    async def _api(request: Request, exc: ApiError):
        return _json(exc.status, exc.detail, exc.field, exc.headers, exc.as_job)

    @app.exception_handler(SpecError)
    async def _spec(request: Request, exc: SpecError):
        e = ApiError.from_spec(exc)
        return _json(e.status, e.detail, e.field)

    @app.exception_handler(StarletteHTTPException)
    async def _http(request: Request, exc: StarletteHTTPException):
        detail = exc.detail if isinstance(exc.detail, str) else str(exc.detail)
        if exc.status_code == 404 and detail == "Not Found":
            detail = f"not found: {request.url.path}"
        elif exc.status_code == 405:
            detail = f"method {request.method} not allowed on {request.url.path}"
        return _json(exc.status_code, detail, None, getattr(exc, "headers", None))

    @app.exception_handler(StorageError)
    async def _storage(request: Request, exc: StorageError):
        log.error("storage: %s", exc)
        return _json(503, f"storage unavailable: {exc}", None, {"Retry-After": str(STORAGE_RETRY_AFTER)})

    @app.exception_handler(sqlite3.Error)
    async def _sqlite(request: Request, exc: sqlite3.Error):  # read-only file, disk full, ...
        log.error("sqlite: %s", exc)
        return _json(503, f"storage unavailable: {' '.join(str(exc).split())}", None,
                     {"Retry-After": str(STORAGE_RETRY_AFTER)})

    @app.exception_handler(Exception)
    async def _unexpected(request: Request, exc: Exception):
        log.exception("unexpected error on %s %s", request.method, request.url.path)
        return _json(500, f"internal error: {type(exc).__name__}", None)
