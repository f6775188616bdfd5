"""Every error is JSON `{"detail": "<field>: <what is allowed, what was given>", "field": "<field>"}`.

pydantic validation errors and core `SpecError`s become 422 naming the field;
HTTP errors keep their status; anything unexpected is a 500 with a JSON body
(and a log line), never an HTML page or a traceback.
"""

from __future__ import annotations

import logging
import re
import sqlite3
from collections import defaultdict
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from starlette.exceptions import HTTPException as StarletteHTTPException

from core.spec.specs import SpecError
from storage import KINDS, StorageError

from . import caching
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


@dataclass(frozen=True)
class _Err:
    """One pydantic error, as the table's entries read it."""

    field: str | None
    msg: str
    got: Any
    ctx: dict

    def text(self, template: str) -> str:
        """`template` with the error's ctx keys, {got} (the value given, repr) and {msg}; "?" for a key missing."""
        return template.format_map(defaultdict(lambda: "?", self.ctx, got=repr(self.got), msg=self.msg))


def _same(template: str) -> Callable[[_Err], tuple[str | None, str]]:
    return lambda e: (e.field, e.text(template))


def _items(bound: str, key: str) -> Callable[[_Err], tuple[str | None, str]]:
    def text(e: _Err):
        n = e.ctx.get(key)
        return e.field, f"must have {bound} {n} item{'s' if n != 1 else ''}, got {e.ctx.get('actual_length')}"
    return text


def _pattern(e: _Err) -> tuple[str | None, str]:
    text = PATTERN_TEXT.get(e.ctx.get("pattern"))
    return e.field, f"must be {text}, got {e.got!r}" if text else e.text("must match {pattern}, got {got}")


def _object(e: _Err) -> tuple[str | None, str]:
    if e.field is None:
        return None, "request body must be a JSON object (Content-Type: application/json)"
    return e.field, "must be an object"


def _value_error(e: _Err) -> tuple[str | None, str]:
    """A validator's "sub.field: text" names a field below the one validated."""
    msg = e.msg.removeprefix("Value error, ")
    m = re.match(r"^([A-Za-z_][\w.\[\]]*): (.*)$", msg)
    if m:
        return (f"{e.field}.{m.group(1)}" if e.field else m.group(1)), m.group(2)
    return e.field, msg


# pydantic error type -> (field, one-line message); any other type keeps pydantic's message
MESSAGES: dict[str, Callable[[_Err], tuple[str | None, str]]] = {
    "int_range": _same("{msg}"), "float_range": _same("{msg}"), "bool_type": _same("{msg}"),  # ours (schemas/common)
    "missing": _same("required"),
    "extra_forbidden": _same("unknown field"),
    "literal_error": _same("must be one of {expected}, got {got}"),
    "enum": _same("must be one of {expected}, got {got}"),
    "union_tag_invalid": lambda e: ("kind", f"must be one of {', '.join(KINDS)}, got {e.ctx.get('tag')!r}"),
    "union_tag_not_found": lambda e: ("kind", f"required: one of {', '.join(KINDS)}"),
    "too_short": _items("at least", "min_length"),
    "too_long": _items("at most", "max_length"),
    "string_too_long": _same("must be at most {max_length} characters"),
    "string_too_short": _same("must be at least {min_length} characters"),
    "string_pattern_mismatch": _pattern,
    "string_type": _same("must be a string, got {got}"),
    "model_type": _object, "model_attributes_type": _object, "dict_type": _object,
    "list_type": _same("must be a list"),
    "json_invalid": lambda e: (None, f"request body is not valid JSON ({e.ctx.get('error', 'parse error')})"),
    "value_error": _value_error,
}


def _message(err: dict[str, Any]) -> tuple[str | None, str]:
    e = _Err(field_path(err.get("loc", ())), err.get("msg", "invalid"), err.get("input"), err.get("ctx") or {})
    return MESSAGES.get(err.get("type", ""), _same("{msg}"))(e)


def validation_error(errors: list[dict]) -> tuple[str, str | None]:
    field, msg = _message(errors[0]) if errors else (None, "invalid request")
    detail = f"{field}: {msg}" if field else msg
    if len(errors) > 1:
        detail += f" (and {len(errors) - 1} more)"
    return detail, field


CONTROL = re.compile(r"[\x00-\x1f\x7f]")


def escape_controls(text: str | None) -> str | None:
    """Control characters (a newline in an unknown key, ...) escaped: every detail stays one line."""
    return None if text is None else CONTROL.sub(lambda m: repr(m.group())[1:-1], text)


def _json(status: int, detail: str, field: str | None, headers: dict | None = None,
          as_job: str | None = None) -> JSONResponse:
    body = {"detail": escape_controls(detail), "field": escape_controls(field)}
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

    @app.exception_handler(caching.NotModified)
    async def _not_modified(request: Request, exc: caching.NotModified):
        return caching.not_modified(exc.tag)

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
