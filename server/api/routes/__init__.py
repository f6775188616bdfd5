"""API routers, one module per resource; `api_router` mounts them under /api."""

from fastapi import APIRouter, Request
from starlette.routing import Match

from . import compare, episodes, jobs, meta, potential, runs, searches, studies, sweeps

api_router = APIRouter(prefix="/api")
for _m in (meta, jobs, runs, episodes, compare, studies, sweeps, searches, potential):
    api_router.include_router(_m.router)
_RESOURCES = list(api_router.routes)  # the resources' routes, before the catch-all below


@api_router.api_route("/{path:path}", methods=["GET", "POST", "PUT", "PATCH", "DELETE"], include_in_schema=False)
def _unknown(path: str, request: Request):
    """A path no route has is a 404; one a route has for other methods, a 405 (this route catches both)."""
    from ..errors import ApiError

    if any(r.matches(request.scope)[0] == Match.PARTIAL for r in _RESOURCES):
        raise ApiError(405, f"method {request.method} not allowed on /api/{path}")
    raise ApiError(404, f"not found: /api/{path}")
