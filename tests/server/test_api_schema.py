"""The API contract: requests generated from the OpenAPI document (schemathesis), for every route, both
those the document allows and those it forbids, are never answered with a 5xx.

The database holds runs with curves and evaluations, and a study, so ids the generator picks from
the ones it has seen reach past the 404s; no worker runs, so submitted jobs stay queued. Hypothesis
is derandomised (the same examples every run) and bounded per operation.
"""

from __future__ import annotations

import pytest
import schemathesis
from hypothesis import HealthCheck, Phase, given, settings
from schemathesis import GenerationMode
from test_api_compare import config, make_runs, trials

from server.api.app import create_app
from server.settings import Settings
from storage import Storage

EXAMPLES = 20  # per operation and mode: 23 operations x 2 modes in well under a minute
# The potential routes solve inline (an exact solve can take seconds): fewer examples there. Documented
# POST /api/potential bodies can take over 10 s (a timeout here, and CPU burnt after it), so only its
# refused bodies are generated; bounding its work is its route's (routes/potential.py).
SLOW = {"GET /api/potential": 3, "POST /api/potential": 10}
NEGATIVE_ONLY = {"POST /api/potential"}


@pytest.fixture(scope="module")
def app(tmp_path_factory):
    path = tmp_path_factory.mktemp("schema") / "h.sqlite"
    storage = Storage(path)
    ids = make_runs(storage, [
        (config(0), "a/s0", [1.0, 2.0, 3.0], trials([1.0, 2.0], [3, None], [False, True]), 2.0),
        (config(1), "a/s1", [2.0, 4.0], trials([4.0], [4], [False]), 3.0),
        (config(2, houses=4), "b", [7.0], None, 7.0),
    ])
    job = storage.create_job("study", {"kind": "study", "name": "s"}, run_ids=ids)
    held = storage.claim_job("w", 1)
    storage.save_study(job["id"], held["attempts"], "s", True, {"studies": {}, "claims": [], "runs": {}})
    storage.finish_job(job["id"], held["attempts"], "succeeded")
    yield create_app(storage=storage, settings=Settings(db_path=path))
    storage.close()


def operations() -> list[str]:
    """Every operation of the document (read at collection time from an app on an empty database)."""
    import tempfile

    with tempfile.TemporaryDirectory(prefix="htlab-schema-") as d:
        storage = Storage(f"{d}/h.sqlite")
        try:
            doc = create_app(storage=storage, settings=Settings(db_path=f"{d}/h.sqlite")).openapi()
        finally:
            storage.close()
    return [f"{m.upper()} {p}" for p, ops in doc["paths"].items() for m in ops]


def exercise(op, mode: GenerationMode, examples: int, failures: list[str], answered: dict[int, int]) -> None:
    @settings(max_examples=examples, deadline=None, derandomize=True, database=None,
              phases=[Phase.explicit, Phase.generate], suppress_health_check=list(HealthCheck))
    @given(case=op.as_strategy(generation_mode=mode))
    def run(case):
        r = case.call()
        answered[r.status_code] = answered.get(r.status_code, 0) + 1
        if r.status_code >= 500:
            failures.append(f"{mode.value}: {case.as_curl_command()} -> {r.status_code} {r.text[:200]}")

    run()


@pytest.fixture(scope="module")
def schema(app):
    return schemathesis.openapi.from_asgi("/openapi.json", app)


@pytest.mark.parametrize("label", operations())
def test_no_generated_request_gets_a_5xx(schema, label):
    op = schema.find_operation_by_label(label)
    has_input = bool(len(op.path_parameters) or len(op.query) or len(op.body))
    failures: list[str] = []
    answered: dict[int, int] = {}
    modes = [GenerationMode.POSITIVE, GenerationMode.NEGATIVE] if has_input else [GenerationMode.POSITIVE]
    for mode in modes[1:] if label in NEGATIVE_ONLY else modes:
        exercise(op, mode, SLOW.get(label, EXAMPLES), failures, answered)
    assert not failures, "\n".join(failures[:5])
    assert answered, f"{label}: no request was generated"


def test_the_check_finds_a_5xx():
    """The same machinery on a route with a planted bug: some documented inputs answer 500."""
    from fastapi import FastAPI, Query
    from fastapi.responses import JSONResponse

    bad = FastAPI()

    @bad.exception_handler(ZeroDivisionError)
    async def _500(request, exc):
        return JSONResponse({"detail": "boom"}, status_code=500)

    @bad.get("/boom")
    def boom(x: int = Query(ge=0, le=3)):
        return {"y": 1 / (x - 2)}

    op = schemathesis.openapi.from_asgi("/openapi.json", bad).find_operation_by_label("GET /boom")
    failures: list[str] = []
    exercise(op, GenerationMode.POSITIVE, EXAMPLES, failures, {})
    assert failures and "500" in failures[0]
