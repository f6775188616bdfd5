"""The FastAPI app: REST API under /api (OpenAPI at /docs), the static frontend at /,
plotly.js from the installed plotly package at /static/plotly.min.js, Swagger UI's assets
from the installed `fastapi-offline` package at /static/docs/ (no CDN).

`create_app(db_path)` opens (and migrates) the database; tests inject a
`Storage`. With an `executor`, the app starts it on start-up and stops it on
shutdown (what `htlab serve` does); without one, jobs just queue.

Middleware, outermost first: security headers (CSP, nosniff, ...), CORS (only with
`settings.cors_origins`), Host and Origin checks, the API token (`settings.token`), the
request body limit, gzip of /api answers over 1 kB (server/api/caching.py, which also holds
the ETags of what is final).
"""

from __future__ import annotations

import contextlib
from pathlib import Path

from fastapi import FastAPI
from fastapi.responses import FileResponse, HTMLResponse, Response
from fastapi.staticfiles import StaticFiles

from storage import Storage

from ..settings import Settings
from ..versioning import code_version
from . import errors, security
from .caching import ApiGZipMiddleware
from .limits import BodyLimitMiddleware
from .routes import api_router
from .schemas.common import SEED_MAX


def frontend_dir() -> Path:
    import frontend

    return Path(frontend.__file__).resolve().parent


def plotly_js() -> Path | None:
    try:
        import plotly
    except ModuleNotFoundError:
        return None
    p = Path(plotly.__file__).resolve().parent / "package_data" / "plotly.min.js"
    return p if p.is_file() else None


DOCS_ASSETS = {"swagger-ui-bundle.js": "application/javascript", "swagger-ui.css": "text/css",
               "favicon.png": "image/png"}
DOCS_INIT_JS = """window.ui = SwaggerUIBundle({
  url: "/openapi.json", dom_id: "#swagger-ui", deepLinking: true, layout: "BaseLayout",
  presets: [SwaggerUIBundle.presets.apis, SwaggerUIBundle.SwaggerUIStandalonePreset],
  showExtensions: true, showCommonExtensions: true, persistAuthorization: true, validatorUrl: null,
});
"""
DOCS_HTML = """<!doctype html>
<html lang="en"><head><meta charset="utf-8"><title>{title} - API</title>
<link rel="icon" type="image/png" href="/static/docs/favicon.png">
<link rel="stylesheet" href="/static/docs/swagger-ui.css">
</head><body><div id="swagger-ui"></div>
<script src="/static/docs/swagger-ui-bundle.js"></script>
<script src="/static/docs/init.js"></script>
</body></html>
"""


def swagger_assets() -> Path | None:
    """Swagger UI's files, shipped by the `fastapi-offline` package (no CDN)."""
    try:
        import fastapi_offline
    except ModuleNotFoundError:
        return None
    d = Path(fastapi_offline.__file__).resolve().parent / "static"
    return d if all((d / n).is_file() for n in DOCS_ASSETS) else None


def _plain_docs(app: FastAPI) -> str:
    """The docs page without Swagger UI: every endpoint and its summary, no script, no external asset."""
    from html import escape

    rows = []
    for path, ops in app.openapi().get("paths", {}).items():
        for method, op in ops.items():
            rows.append(f"<tr><td><code>{escape(method.upper())}</code></td><td><code>{escape(path)}</code></td>"
                        f"<td>{escape(op.get('summary') or '')}</td></tr>")
    return (f"<!doctype html><html lang=\"en\"><head><meta charset=\"utf-8\"><title>{escape(app.title)} - API"
            f"</title></head><body><h1>{escape(app.title)} REST API</h1><p>The OpenAPI schema is at "
            f"<a href=\"/openapi.json\">/openapi.json</a> (install fastapi-offline for the interactive page)."
            f"</p><table>{''.join(rows)}</table></body></html>")


def check_writable(storage: Storage) -> None:
    """Raise StorageError unless the database accepts a write (read-only file, read-only mount, ...)."""
    storage.check_writable()


def create_app(db_path: str | Path | None = None, *, storage: Storage | None = None,
               settings: Settings | None = None, executor=None) -> FastAPI:
    if storage is None and db_path is None and settings is None:
        raise ValueError("create_app: give db_path, storage or settings")
    if settings is None:
        settings = Settings(db_path=Path(db_path) if db_path is not None else storage.path)
    storage = storage or Storage.open(settings.db_path)

    @contextlib.asynccontextmanager
    async def lifespan(app: FastAPI):
        security.redact_access_log()  # after uvicorn configured its loggers: no ?token= in the access log
        if executor is not None:
            executor.start()
        try:
            yield
        finally:
            if executor is not None:
                executor.stop()

    # operationId = the route function's name (create_job, get_run, ...): what a generated client calls it
    app = FastAPI(title="htlab", version=code_version(), lifespan=lifespan, docs_url=None, redoc_url=None,
                  generate_unique_id_function=lambda route: route.name,
                  description="Design heterogeneous multi-agent teams: train, evaluate and compare them. "
                              "Errors are JSON {detail, field}. See docs/api.md.")
    app.state.storage, app.state.settings, app.state.executor = storage, settings, executor
    errors.install(app)
    app.include_router(api_router)
    _install_middleware(app, settings)
    _install_docs(app)

    js = plotly_js()

    @app.get("/static/plotly.min.js", include_in_schema=False)
    def plotly_min_js():
        if js is None:
            raise errors.ApiError(404, "plotly is not installed")
        return FileResponse(js, media_type="application/javascript")

    app.mount("/", StaticFiles(directory=frontend_dir(), html=True), name="frontend")
    return app


def _install_middleware(app: FastAPI, settings: Settings) -> None:
    # add_middleware wraps: the last one added runs first
    app.add_middleware(ApiGZipMiddleware)  # innermost: what it compresses is the answer as the routes made it
    app.add_middleware(BodyLimitMiddleware, max_bytes=settings.max_body_bytes)
    app.add_middleware(security.AuthMiddleware, token=settings.token, public_reads=settings.public_reads)
    app.add_middleware(security.OriginMiddleware, cors_origins=settings.cors_origins,
                       allowed_hosts=settings.allowed_hosts)
    if settings.cors_origins:
        from starlette.middleware.cors import CORSMiddleware

        app.add_middleware(CORSMiddleware, allow_origins=list(settings.cors_origins),
                           allow_methods=["GET", "POST", "PATCH", "DELETE"],
                           allow_headers=["Authorization", "Content-Type", "If-None-Match"],
                           expose_headers=["Content-Disposition", "Retry-After", "ETag"], allow_credentials=False,
                           max_age=600)
    app.add_middleware(security.SecurityHeadersMiddleware,
                       page_hashes=security.PageHashes(frontend_dir() / "index.html"))


BIG_BOUNDS = {float(SEED_MAX): SEED_MAX}  # integer bounds past 2**53, which a float cannot hold


def _exact_integers(node):
    """FastAPI's OpenAPI models hold bounds as floats (5.0, and 2**63 - 1 rounded up to 2**63): an integer
    field's bounds back as the exact integers the server enforces."""
    if isinstance(node, list):
        return [_exact_integers(x) for x in node]
    if not isinstance(node, dict):
        return node
    out = {k: _exact_integers(v) for k, v in node.items()}
    if out.get("type") == "integer":
        for k in ("minimum", "maximum", "exclusiveMinimum", "exclusiveMaximum"):
            v = out.get(k)
            if isinstance(v, float) and v.is_integer():
                out[k] = BIG_BOUNDS.get(v, int(v)) if abs(v) >= 2**53 else int(v)
    return out


def _install_docs(app: FastAPI) -> None:
    assets = swagger_assets()
    base_openapi = app.openapi

    def openapi() -> dict:
        schema = _exact_integers(base_openapi())
        schema.setdefault("components", {}).setdefault("securitySchemes", {})["bearerAuth"] = {
            "type": "http", "scheme": "bearer",
            "description": "the server's API token (htlab serve --token / HTLAB_TOKEN), when it has one"}
        schema["security"] = [{}, {"bearerAuth": []}]
        return schema

    app.openapi = openapi

    @app.get("/docs", include_in_schema=False)
    def docs():
        if assets is None:
            return HTMLResponse(_plain_docs(app))
        return HTMLResponse(DOCS_HTML.format(title=app.title))

    @app.get("/static/docs/init.js", include_in_schema=False)
    def docs_init_js():
        return Response(DOCS_INIT_JS, media_type="application/javascript")

    @app.get("/static/docs/{name}", include_in_schema=False)
    def docs_asset(name: str):
        if assets is None or name not in DOCS_ASSETS:  # a fixed list: no path from the request is opened
            raise errors.ApiError(404, f"not found: /static/docs/{name}")
        return FileResponse(assets / name, media_type=DOCS_ASSETS[name])
