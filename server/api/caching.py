"""Validators for what never changes once it is final (issue 23): a finished run's detail, curve and
evaluation (JSON and CSV), Compare over finished runs, a finished job's summary (study, sweep, search) and
its CSVs. Each such response carries a weak `ETag` and `Cache-Control: private, no-cache` (the client may
keep it but asks again every time); a request whose `If-None-Match` names the current tag gets `304 Not
Modified` with no body, and the server neither reads the body's rows nor computes its statistics.

The tag is a hash of what decides the body: the path and query, the code version (another htlab may
present the same rows differently), and the rows' own `updated_at`: a run's moves with every write of
its own (a new evaluation, a label or tag edit), so an edit after the end is a new tag too. Anything not
final (a running run, a queued job) gets no tag: it changes with every round, and the dashboard polls
it incrementally (`?after=`) anyway.

`server/api/app.py` also compresses every /api response over 1 kB (JSON, CSV) for a client that accepts
gzip (`ApiGZipMiddleware`).
"""

from __future__ import annotations

import hashlib

from fastapi import Request, Response
from starlette.middleware.gzip import GZipMiddleware
from starlette.types import ASGIApp, Receive, Scope, Send

from storage import FINAL

from ..versioning import code_version

CACHE_CONTROL = "private, no-cache"
NOT_MODIFIED = {304: {"description": "Not Modified: the If-None-Match tag is still current (a finished run or job); "
                                     "no body"}}  # the routes' OpenAPI responses


def etag(request: Request, *parts) -> str:
    """A weak validator of `parts` for this request's path and query (weak: gzip changes the bytes)."""
    key = repr((request.url.path, sorted(request.query_params.multi_items()), code_version(), parts))
    return 'W/"' + hashlib.blake2b(key.encode(), digest_size=12).hexdigest() + '"'


def run_tag(request: Request, run: dict | None) -> str | None:
    """A finished run's tag; None while it may still change (queued, running)."""
    if run is None or run["status"] not in FINAL:
        return None
    return etag(request, "run", run["id"], run["updated_at"], run["status"])


def runs_tag(request: Request, runs: list[dict]) -> str | None:
    """The tag of a response over several runs (Compare): only when every one is finished."""
    if not runs or any(r["status"] not in FINAL for r in runs):
        return None
    return etag(request, "runs", [(r["id"], r["updated_at"], r["status"]) for r in runs])


def job_tag(request: Request, job: dict | None) -> str | None:
    """A finished job's tag (its summary is written before it ends and never after)."""
    if job is None or job["status"] not in FINAL:
        return None
    return etag(request, "job", job["id"], job["updated_at"], job["status"])


def _strip(tag: str) -> str:
    tag = tag.strip()
    return tag[2:] if tag.startswith("W/") else tag


def fresh(request: Request, tag: str | None) -> bool:
    """Whether the client already has the body of `tag` (If-None-Match, compared weakly)."""
    if tag is None:
        return False
    asked = request.headers.get("if-none-match")
    if not asked:
        return False
    return asked.strip() == "*" or _strip(tag) in {_strip(t) for t in asked.split(",")}


class NotModified(Exception):
    """Raised by `check` when the client already holds the current body; the app answers 304
    (server.api.errors.install), so a route reads no rows past its check."""

    def __init__(self, tag: str):
        super().__init__(tag)
        self.tag = tag


def check(request: Request, tag: str | None, response: Response | None = None) -> None:
    """A cached route's one line: raise NotModified when If-None-Match names `tag`, else give `response`
    (the route's, for a body FastAPI serialises) its validator. A route returning its own Response (a CSV)
    marks that one with `mark`."""
    if fresh(request, tag):
        raise NotModified(tag)
    if response is not None:
        mark(response, tag)


def not_modified(tag: str) -> Response:
    return Response(status_code=304, headers={"ETag": tag, "Cache-Control": CACHE_CONTROL})


def mark(response: Response, tag: str | None) -> Response:
    """Give a response its validator (nothing for what is not final)."""
    if tag is not None:
        response.headers["ETag"] = tag
        response.headers["Cache-Control"] = CACHE_CONTROL
    return response


class ApiGZipMiddleware:
    """gzip for the API's responses over `minimum_size` bytes when the client accepts it; the static files
    (the dashboard, plotly.js) are left to the browser's cache as they are. Level 5: most of the saving
    (a curve's JSON to about a fifth) for a fraction of level 9's CPU."""

    def __init__(self, app: ASGIApp, minimum_size: int = 1024, compresslevel: int = 5):
        self.app = app
        self.gzip = GZipMiddleware(app, minimum_size=minimum_size, compresslevel=compresslevel)

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] == "http" and scope["path"].startswith("/api/"):
            await self.gzip(scope, receive, send)
        else:
            await self.app(scope, receive, send)
