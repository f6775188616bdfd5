"""Bad input: any body, query or path gives a 2xx, or a 4xx with a JSON error naming the field; never a 500,
never a hang. Inputs are drawn from the API's own OpenAPI schema (every field, its bounds, just inside and just
outside them) mixed with arbitrary JSON; the core specs get the same treatment. Also: bodies over 1 MiB are
refused (413, streamed or not), the queue is bounded (429 with Retry-After), unknown ids are 404."""

from __future__ import annotations

import json
import re
import threading
import time
from urllib.parse import quote

import httpx
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from rel_helpers import ThreadServer
from server_helpers import drain, train_body

from core.evaluation.evaluate import EvalConfig
from core.experiments.configs import build_config
from core.learning.config import config_from_dict
from core.spec.presets import PRESETS, SCENARIOS
from core.spec.specs import SpecError, agent_from_dict, scenario_from_dict, team_from_dict
from server.api.app import create_app
from server.api.schemas.common import MAX_ID

FIXTURES = [HealthCheck.function_scoped_fixture, HealthCheck.too_slow]
SLOW_REQUEST = 10.0  # seconds: "never a hang" (each request is bounded work; this is generous)
EVIL = ["", " ", "../../etc/passwd", "=cmd|' /C calc'!A0", "\x00", "é" * 70, "a" * 5000, "1e400", "-0", "NaN",
        "null", "[]", "{}", "fig4-nh1", "true"]
scalars = (st.none() | st.booleans() | st.integers(-2**70, 2**70) | st.floats(allow_nan=True, allow_infinity=True)
           | st.text(max_size=12) | st.sampled_from(EVIL))
junk = st.recursive(scalars, lambda c: st.lists(c, max_size=3) | st.dictionaries(st.text(max_size=8), c, max_size=3),
                    max_leaves=8)


# ---------------------------------------------------------------------------- inputs from the OpenAPI schema
def from_schema(s: dict, defs: dict, depth: int = 0) -> st.SearchStrategy:
    """Values for a JSON schema: mostly near-valid (bounds, just past them), sometimes arbitrary JSON."""
    if "$ref" in s:
        return from_schema(defs[s["$ref"].rsplit("/", 1)[1]], defs, depth)
    if "anyOf" in s or "oneOf" in s:
        return st.one_of([from_schema(x, defs, depth) for x in s.get("anyOf", s.get("oneOf"))])
    t = s.get("type")
    if "const" in s:
        base = st.just(s["const"])
    elif "enum" in s:
        base = st.sampled_from(s["enum"])
    elif t == "object" and "properties" in s:
        if depth > 3:
            return st.just({})
        props = {k: from_schema(v, defs, depth + 1) for k, v in s["properties"].items()}
        req = [k for k in s.get("required", []) if k in props]
        base = st.fixed_dictionaries({k: props[k] for k in req},
                                     optional={k: v for k, v in props.items() if k not in req})
        if req:  # now and then a required field is missing
            drop = st.builds(lambda d, k: {x: v for x, v in d.items() if x != k}, base, st.sampled_from(req))
            base = st.one_of(base, base, base, base, drop)
    elif t == "object":
        base = st.dictionaries(st.text(max_size=6), junk, max_size=2)
    elif t == "array":
        n = s.get("maxItems", 3)
        base = st.lists(from_schema(s.get("items", {}), defs, depth + 1), max_size=min(n + 1, 4))
    elif t == "integer":
        lo, hi = s.get("minimum", -10), s.get("maximum", 10**6)
        base = st.sampled_from([lo - 1, lo, hi, hi + 1]) | st.integers(lo, min(hi, lo + 1000))
    elif t == "number":
        lo = s.get("minimum", s.get("exclusiveMinimum", -10.0))
        hi = s.get("maximum", 10.0 ** 6)
        base = st.sampled_from([lo - 1e-9, lo, hi, hi + 1e-9, hi * 2 + 1]) | st.floats(lo, hi)
    elif t == "string":
        presets = list(PRESETS) + ["fig4a", "fig5a", "nope"]
        base = st.text(max_size=s.get("maxLength", 20) + 2) | st.sampled_from(presets + EVIL)
    elif t == "boolean":
        base = st.booleans()
    elif t == "null":
        base = st.none()
    else:
        base = junk
    return st.one_of(base, base, base, base, base, junk)  # 5 : 1 near-valid : arbitrary


def _schemas(app):
    doc = app.openapi()
    return doc, doc["components"]["schemas"]


def job_bodies(app) -> st.SearchStrategy:
    _, defs = _schemas(app)
    kinds = [from_schema(defs[n], defs) for n in ("TrainPresetJobCreate", "TrainConfigJobCreate", "EvaluateJobCreate",
                                                  "StudyNamedJobCreate", "StudyCustomJobCreate")]
    return st.one_of(*kinds, st.dictionaries(st.sampled_from(["kind", "preset", "config", "x"]), junk, max_size=3))


# (container schema, its place in a body, a valid body to put a value there)
MUTABLE = [("TrainPresetJobCreate", ""), ("ConfigIn", "config"), ("ScenarioIn", "config.scenario"),
           ("LearnerIn", "config.learner"), ("AgentIn", "config.team.agents[0]"), ("EvaluationIn", "evaluation"),
           ("StudyNamedJobCreate", "study:"), ("EvaluateJobCreate", "evaluate:")]


def one_field_changed(app, run_id: int) -> st.SearchStrategy:
    """A valid body with one field (at any depth) set to a value from its schema, near-valid or not:
    (body, dotted path of that field)."""
    _, defs = _schemas(app)

    def place(container, prefix, key, value):
        if prefix == "study:":
            return {"kind": "study", "study": "fig4a", "quick": True, key: value}, key
        if prefix == "evaluate:":
            return {"kind": "evaluate", "run_id": run_id, "trials": 10, key: value}, key
        body = {"kind": "train", "preset": "fig4-nh1", "episodes": 8}
        if prefix == "":
            return {**body, key: value}, key
        if prefix == "config.team.agents[0]":
            return {**body, "config": {"team": {"agents": [{key: value}, {}, {}]}}}, f"{prefix}.{key}"
        node = body
        for part in prefix.split("."):
            node = node.setdefault(part, {})
        node[key] = value
        return body, f"{prefix}.{key}"

    options = []
    for name, prefix in MUTABLE:
        for key, sub in defs[name]["properties"].items():
            if key == "kind":
                continue
            options.append(st.builds(place, st.just(name), st.just(prefix), st.just(key), from_schema(sub, defs)))
    return st.one_of(options)


def get_requests(app) -> st.SearchStrategy:
    """(path, query params) for every GET endpoint under /api, from its declared parameters."""
    doc, defs = _schemas(app)
    options = []
    for path, ops in doc["paths"].items():
        if "get" not in ops or not path.startswith("/api"):
            continue
        params = ops["get"].get("parameters", [])
        path_params = {p["name"]: from_schema(p["schema"], defs) | st.integers(1, 3) for p in params
                       if p["in"] == "path"}
        query = {p["name"]: from_schema(p["schema"], defs) for p in params if p["in"] == "query"}
        options.append(st.tuples(st.just(path), st.fixed_dictionaries(path_params),
                                 st.fixed_dictionaries({}, optional=query)))
    return st.one_of(options)


def _text(v) -> str:
    return v if isinstance(v, str) else json.dumps(v) if not isinstance(v, float) else repr(v)


def check_error(r, body_is_object: bool = True) -> None:
    assert r.status_code < 500, (r.status_code, r.text[:500])
    if r.status_code < 400:
        return
    err = r.json()
    # a valid request beyond one request's work also names the job kind that computes it (docs/api.md)
    assert set(err) - {"as_job"} == {"detail", "field"} and isinstance(err["detail"], str) and err["detail"], err
    assert err.get("as_job", "potential") == "potential" and (r.status_code == 422 or "as_job" not in err), err
    assert "\n" not in err["detail"] and "Traceback" not in err["detail"]
    if r.status_code == 404 and err["detail"].startswith("not found: /"):
        return  # no such route (a %2F in an id makes two path segments): there is no field to name
    if r.status_code in (404, 409, 422) and body_is_object:
        assert isinstance(err["field"], str) and err["field"], err  # names the field
    if r.status_code == 422 and body_is_object:
        assert err["detail"].startswith(err["field"] + ": "), err  # "<field>: <allowed>, got <given>"


@pytest.fixture
def api(make_client, settings):
    c = make_client(max_queued=10**9)
    job = c.post("/api/jobs", json=train_body(16, evaluation={"trials": 8})).json()  # something real to read
    assert drain(settings) == ["succeeded"]
    c.run_id = job["run_id"]
    return c


def test_any_job_body_is_2xx_or_a_4xx_naming_the_field(api):
    @settings(max_examples=250, deadline=None, suppress_health_check=FIXTURES)
    @given(body=job_bodies(api.app))
    def prop(body):
        t0 = time.monotonic()
        r = api.post("/api/jobs", content=json.dumps(body), headers={"content-type": "application/json"})
        assert time.monotonic() - t0 < SLOW_REQUEST
        assert r.status_code in (201, 404, 409, 422), (r.status_code, r.text[:300], body)
        check_error(r, isinstance(body, dict))

    prop()


def test_one_bad_field_is_the_field_named(api):
    seen = {}

    @settings(max_examples=300, deadline=None, suppress_health_check=FIXTURES)
    @given(case=one_field_changed(api.app, 1))
    def prop(case):
        body, path = case
        r = api.post("/api/jobs", content=json.dumps(body), headers={"content-type": "application/json"})
        assert r.status_code in (201, 404, 409, 422), (r.status_code, r.text[:300], body)
        check_error(r)
        seen[r.status_code] = seen.get(r.status_code, 0) + 1
        if r.status_code == 422:
            field = r.json()["field"]
            container = path.rsplit(".", 1)[0] if "." in path else ""
            # the field itself (or inside it); or, for the core's cross-field rules and work bounds, a field
            # beside it or the episodes it multiplies
            assert (field == path or field.startswith((path + ".", path + "["))
                    or (container and field.startswith(container + "."))
                    or field in ("episodes", "evaluation.trials", "config.learner.buffer_size")), (field, path, body)

    prop()
    assert seen.get(201, 0) > 10 and seen.get(422, 0) > 10, seen  # both sides of the bounds were hit


def test_any_query_or_path_is_2xx_or_a_4xx_naming_the_field(api):
    @settings(max_examples=250, deadline=None, suppress_health_check=FIXTURES)
    @given(req=get_requests(api.app))
    def prop(req):
        path, path_params, query = req
        url = re.sub(r"\{(\w+)\}", lambda m: quote(_text(path_params[m.group(1)]), safe="") or "%20", path)
        t0 = time.monotonic()
        r = api.get(url, params={k: _text(v) for k, v in query.items()})
        assert time.monotonic() - t0 < SLOW_REQUEST
        assert r.status_code in (200, 404, 422, 503), (r.status_code, url, query, r.text[:300])
        check_error(r)

    prop()


@settings(max_examples=60, deadline=None, suppress_health_check=FIXTURES)
@given(content=st.binary(max_size=300) | st.text(max_size=300).map(str.encode),
       ctype=st.sampled_from(["application/json", "text/plain", "application/x-www-form-urlencoded", None,
                              "multipart/form-data; boundary=x", "application/json; charset=latin-1"]))
def test_any_raw_body_is_a_4xx_json_error(client, content, ctype):
    r = client.post("/api/jobs", content=content, headers={"content-type": ctype} if ctype else {})
    assert 400 <= r.status_code < 500 or r.status_code == 201, r.text[:300]
    check_error(r, body_is_object=False)


@settings(max_examples=25, deadline=None, suppress_health_check=FIXTURES)
@given(job_id=st.integers(100, MAX_ID), run_id=st.integers(100, MAX_ID))
def test_unknown_ids_are_404_and_ids_out_of_range_422(client, job_id, run_id):
    for method, url, field in [("GET", f"/api/jobs/{job_id}", "job_id"),
                               ("POST", f"/api/jobs/{job_id}/cancel", "job_id"),
                               ("GET", f"/api/runs/{run_id}", "run_id"), ("DELETE", f"/api/runs/{run_id}", "run_id"),
                               ("GET", f"/api/runs/{run_id}/curve.csv", "run_id"),
                               ("GET", f"/api/runs/{run_id}/evaluation", "run_id"),
                               ("GET", f"/api/studies/{job_id}", "job_id"),
                               ("GET", f"/api/compare?runs={run_id}", "runs")]:
        r = client.request(method, url)
        assert r.status_code == 404 and r.json()["field"] == field, (url, r.text)
    r = client.post("/api/jobs", json={"kind": "evaluate", "run_id": run_id})
    assert r.status_code == 404 and r.json()["field"] == "run_id"
    for url in (f"/api/jobs/{MAX_ID + job_id}", f"/api/runs/{MAX_ID + run_id}", f"/api/runs/-{run_id}"):
        assert client.get(url).status_code == 422


# ---------------------------------------------------------------------------- the core specs
config_keys = st.sampled_from(["scenario", "team", "learner", "episodes", "seed", "reward", "preset", "rounds", "x"])
scenario_keys = st.sampled_from(["houses", "auxiliary", "levels", "rescue", "horizon", "discount", "initial",
                                 "sudden_event", "deadline", "system_reward", "system_w", "transition", "observation",
                                 "comm", "name", "x"])
agent_keys = st.sampled_from(["fire", "rescue", "sensing", "comm", "theta", "b_th", "u", "w", "name", "x"])
agents = st.dictionaries(agent_keys, junk, max_size=4)
teams = st.fixed_dictionaries({}, optional={"agents": st.lists(agents, max_size=4) | junk, "name": junk})
scenarios = st.dictionaries(scenario_keys, junk | st.integers(0, 40), max_size=4)
configs = st.fixed_dictionaries({}, optional={"scenario": scenarios | junk, "team": teams | junk,
                                              "learner": st.dictionaries(st.text(max_size=12), junk, max_size=3),
                                              "episodes": junk | st.integers(-1, 10), "seed": junk, "reward": junk})


def _spec_call(fn, *a, **kw):
    try:
        fn(*a, **kw)
    except SpecError as e:
        assert isinstance(e.field, str) and e.field and str(e).startswith(e.field + ": "), e


@settings(max_examples=150, deadline=None)
@given(preset=st.none() | st.sampled_from([*PRESETS, "nope", ""]), config=configs | junk,
       extra=st.dictionaries(config_keys, junk, max_size=2))
def test_core_build_config_validates_or_raises_spec_error_naming_the_field(preset, config, extra):
    cfg = {**config, **extra} if isinstance(config, dict) else config
    if preset is None and not isinstance(cfg, dict):
        cfg = {"x": cfg}
    _spec_call(build_config, preset, cfg if isinstance(cfg, dict) else None)
    _spec_call(config_from_dict, cfg)


@settings(max_examples=150, deadline=None)
@given(agent=agents | junk, team=teams | junk, scenario=scenarios | junk,
       ev=st.fixed_dictionaries({}, optional={k: junk for k in ("trials", "seed", "sudden_event", "deadline", "horizon",
                                                                 "auxiliary", "heavy", "baselines")}))
def test_core_specs_validate_or_raise_spec_error_naming_the_field(agent, team, scenario, ev):
    _spec_call(agent_from_dict, agent)
    _spec_call(team_from_dict, team)
    _spec_call(scenario_from_dict, scenario)
    if isinstance(ev.get("baselines"), list | tuple) or "baselines" not in ev:
        _spec_call(lambda: EvalConfig(**ev).validate(SCENARIOS["disaster-relief"]))


# ---------------------------------------------------------------------------- size and queue bounds
MiB = 1 << 20


@pytest.fixture
def served(storage, settings):
    with ThreadServer(create_app(storage=storage, settings=settings)) as s:
        yield s


def _chunks(total: int, size: int = 64 * 1024):
    sent = 0
    while sent < total:
        n = min(size, total - sent)
        sent += n
        yield b" " * n


def test_bodies_over_1_mib_are_refused_with_413_streamed_or_not(served):
    with httpx.Client(base_url=served.url, timeout=30) as c:
        big = b'{"kind": "train", "label": "' + b"x" * MiB + b'"}'
        r = c.post("/api/jobs", content=big, headers={"content-type": "application/json"})  # Content-Length
        assert r.status_code == 413 and r.json()["detail"].startswith("request body too large: at most 1048576")
        r = c.post("/api/jobs", content=_chunks(2 * MiB), headers={"content-type": "application/json"})  # chunked
        assert r.status_code == 413 and "more than 1048576 bytes" in r.json()["detail"]
        r = c.post("/api/jobs", content=_chunks(50 * MiB), headers={"content-type": "application/json"})
        assert r.status_code == 413  # refused at the limit, not after reading 50 MiB
        pad = b'{"kind": "train", "preset": "fig4-nh1", "label": "' + b"x" * (MiB - 100) + b'"}'
        r = c.post("/api/jobs", content=pad, headers={"content-type": "application/json"})  # just under: read it
        assert r.status_code == 422 and r.json()["field"] == "label"
        assert c.get("/api/health").status_code == 200  # the server is fine


def test_a_full_queue_answers_429_with_retry_after(make_client):
    c = make_client(max_queued=3, queue_retry_after=7)
    ids = [c.post("/api/jobs", json=train_body(8)).json()["id"] for _ in range(3)]
    r = c.post("/api/jobs", json=train_body(8))
    assert r.status_code == 429 and r.headers["retry-after"] == "7"
    assert r.json()["detail"].startswith("the job queue is full (3 jobs queued, at most 3)")
    assert c.post(f"/api/jobs/{ids[0]}/cancel").status_code == 200  # room again
    assert c.post("/api/jobs", json=train_body(8)).status_code == 201


def test_the_queue_bound_holds_under_concurrent_submissions(storage, settings):
    import dataclasses

    app = create_app(storage=storage, settings=dataclasses.replace(settings, max_queued=5))
    with ThreadServer(app) as s:
        codes = []

        def submit():
            with httpx.Client(base_url=s.url, timeout=30) as c:
                codes.extend(c.post("/api/jobs", json=train_body(8)).status_code for _ in range(3))

        threads = [threading.Thread(target=submit) for _ in range(8)]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
    assert sorted(codes) == [201] * 5 + [429] * 19
    assert storage.job_counts()["queued"] == 5


def test_a_request_beyond_one_requests_work_is_a_422_naming_the_field_and_the_job_kind(api):
    """The example hypothesis found (a preset beyond the exact solver's budget): check_error's shape, plus as_job."""
    r = api.get("/api/potential", params={"preset": "disaster-relief-aux"})
    assert r.status_code == 422 and r.json()["as_job"] == "potential" and r.json()["field"] == "preset", r.text
    check_error(r)
