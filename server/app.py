"""The FastAPI app: REST API under /api (OpenAPI at /docs), the static frontend at /,
plotly.js from the installed plotly package at /static/plotly.min.js.

`create_app(db_path)` opens (and migrates) the database; tests inject a
`Storage`. With an `executor`, the app starts it on start-up and stops it on
shutdown (what `htlab serve` does); without one, jobs just queue.
"""

from __future__ import annotations

import contextlib
from pathlib import Path

from fastapi import FastAPI
from fastapi.responses import FileResponse
from fastapi.staticfiles import StaticFiles

from storage import Storage

from . import errors
from .routes import api_router
from .settings import Settings
from .versioning import code_version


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


def create_app(db_path: str | Path | None = None, *, storage: Storage | None = None,
               settings: Settings | None = None, executor=None) -> FastAPI:
    if storage is None and db_path is None and settings is None:
        raise ValueError("create_app: give db_path, storage or settings")
    if settings is None:
        settings = Settings(db_path=Path(db_path) if db_path is not None else storage.path)
    storage = storage or Storage.open(settings.db_path)

    @contextlib.asynccontextmanager
    async def lifespan(app: FastAPI):
        if executor is not None:
            executor.start()
        try:
            yield
        finally:
            if executor is not None:
                executor.stop()

    app = FastAPI(title="htlab", version=code_version(), lifespan=lifespan,
                  description="Design heterogeneous multi-agent teams: train, evaluate and compare them. "
                              "Errors are JSON {detail, field}. See docs/api.md.")
    app.state.storage, app.state.settings, app.state.executor = storage, settings, executor
    errors.install(app)
    app.include_router(api_router)

    js = plotly_js()

    @app.get("/static/plotly.min.js", include_in_schema=False)
    def plotly_min_js():
        if js is None:
            raise errors.ApiError(404, "plotly is not installed")
        return FileResponse(js, media_type="application/javascript")

    app.mount("/", StaticFiles(directory=frontend_dir(), html=True), name="frontend")
    return app
