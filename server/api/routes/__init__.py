"""API routers, one module per resource; `api_router` mounts them under /api."""

from fastapi import APIRouter

from . import compare, episodes, jobs, meta, potential, runs, searches, studies, sweeps

api_router = APIRouter(prefix="/api")
for _m in (meta, jobs, runs, episodes, compare, studies, sweeps, searches, potential):
    api_router.include_router(_m.router)


@api_router.api_route("/{path:path}", methods=["GET", "POST", "PUT", "PATCH", "DELETE"], include_in_schema=False)
def _unknown(path: str):
    from ..errors import ApiError

    raise ApiError(404, f"not found: /api/{path}")
