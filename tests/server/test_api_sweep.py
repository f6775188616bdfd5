"""Sweep jobs through the API (run in-process by drain()): a small sweep runs to the end and its summary agrees
with the runs' own evaluations, with the same plan run locally (`htlab sweep`) and with its CSVs; bad input
is a 422 naming the field; the OpenAPI document carries the sweep's constraints."""

from __future__ import annotations

import json

import pytest
from server_helpers import FAST, assert_revalidated, drain, num, parse_csv

from core.experiments import sweep
from server.cli import main

BODY = {"kind": "sweep", "preset": "fig4-nh1", "config": FAST, "episodes": 16, "trials": 20, "seeds": 2,
        "vary": [{"field": "theta", "agents": [0], "values": [0.5, 5]}]}


@pytest.fixture
def done_sweep(client, settings):
    r = client.post("/api/jobs", json=BODY)
    assert r.status_code == 201, r.text
    job = r.json()
    assert job["kind"] == "sweep" and len(job["run_ids"]) == 4 and job["episodes_total"] == 4 * 16
    assert drain(settings) == ["succeeded"]
    return job["id"]


def test_a_small_sweep_runs_to_the_end(client, done_sweep, tmp_path):
    s = client.get(f"/api/sweeps/{done_sweep}").json()
    assert s["status"] == "succeeded" and s["runs"] == 4 and s["request"]["vary"] == BODY["vary"]
    res = s["results"]
    assert res["shape"] == [2] and [pt["label"] for pt in res["points"]] == ["theta[0]=0.5", "theta[0]=5"]
    result = client.get(f"/api/jobs/{done_sweep}").json()["result"]
    assert result.pop("local")["pieces"] == 1  # one worker: its 4 runs as one piece (server/executors/farm.py)
    assert result == {"sweep": "sweep", "points": 2, "runs": 4}
    runs = {r["label"]: r for r in res["runs"]}
    for pt in res["points"]:
        # the per-seed scores are the runs' own evaluations, as GET /api/runs/{id}/evaluation serves them
        ev = [client.get(f"/api/runs/{runs[lab]['run_id']}/evaluation").json() for lab in pt["runs"]]
        assert pt["seed_scores"] == [e["summary"]["team"]["mean"] for e in ev]
        assert pt["score"]["mean"] == pytest.approx(sum(pt["seed_scores"]) / 2)
        assert set(pt["baselines"]) == {"random", "stay", "worst", "optimum", "planner"}
        assert pt["potential"]["method"] == "exact" and pt["planner"]["method"] == "exact"
        assert pt["planner_fraction"]["mean"] is not None
        assert pt["curve"]["system_score"]["episode"][-1] == 15 and pt["curve"]["system_score"]["n"][-1] == 2
    # every chart's CSV holds the summary's numbers
    for chart in sweep.CHARTS:
        r = client.get(f"/api/sweeps/{done_sweep}/{chart}.csv")
        assert r.status_code == 200 and r.headers["content-type"].startswith("text/csv")
        assert f"sweep-job{done_sweep}-{chart}.csv" in r.headers["content-disposition"]
        rows = parse_csv(r.text)
        if chart == "curves":
            assert len(rows) == sum(len(pt["curve"]["system_score"]["episode"]) for pt in res["points"])
        else:
            assert [row["point"] for row in rows] == [pt["label"] for pt in res["points"]]
    assert_revalidated(client, f"/api/sweeps/{done_sweep}", f"/api/sweeps/{done_sweep}/score.csv")
    rows = parse_csv(client.get(f"/api/sweeps/{done_sweep}/score.csv").text)
    assert [num(row["score_mean"]) for row in rows] == [pt["score"]["mean"] for pt in res["points"]]
    # the same plan in this process (htlab sweep) gives the same numbers
    spec = {k: v for k, v in BODY.items() if k != "kind"}
    (tmp_path / "spec.json").write_text(json.dumps(spec))
    assert main(["sweep", "--spec", str(tmp_path / "spec.json"), "--out", str(tmp_path / "out")]) == 0
    local = json.loads((tmp_path / "out" / "summary.json").read_text())
    for a, b in zip(local["points"], res["points"], strict=True):
        assert a["seed_scores"] == b["seed_scores"] and a["failure_rate"] == b["failure_rate"]
        assert a["curve"] == b["curve"] and a["baselines"] == b["baselines"]
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == sorted(
        ["summary.json", *(f"{c}.csv" for c in sweep.CHARTS)])


def test_sweep_before_and_without_results(client):
    job = client.post("/api/jobs", json=BODY).json()
    s = client.get(f"/api/sweeps/{job['id']}").json()
    assert s["status"] == "queued" and s["results"] is None
    r = client.get(f"/api/sweeps/{job['id']}/score.csv")
    assert r.status_code == 404 and r.json()["field"] == "job_id"
    assert client.get("/api/sweeps/999").status_code == 404
    r = client.get(f"/api/sweeps/{job['id']}/pie.csv")
    assert r.status_code == 422 and r.json()["field"] == "chart"


@pytest.mark.parametrize("change,field,words", [
    ({"vary": [{"field": "colour", "values": [1]}]}, "vary[0].field", "got 'colour'"),
    ({"vary": [{"field": "theta", "values": []}]}, "vary[0].values", "at least 1 item"),
    ({"vary": [{"field": "theta", "values": list(range(17))}]}, "vary[0].values", "at most 16 items"),
    ({"vary": [{"field": "theta", "values": [0.5, -2]}]}, "vary[0].values[1]", "theta must be a number in [0.0"),
    ({"vary": [{"field": "horizon", "values": [501]}]}, "vary[0].values[0]", "horizon must be an integer in 1..500"),
    ({"vary": [{"field": "theta", "values": [1, True]}]}, "vary[0].values[1]", "a number, a string or null, got True"),
    ({"vary": [{"field": "theta", "values": ["x"]}]}, "vary[0].values[0]", "theta must be a finite number"),
    ({"vary": [{"field": "theta", "agents": [3], "values": [1]}]}, "vary[0].agents[0]", "the team has 3 agents"),
    ({"vary": [{"field": "theta", "agents": [99], "values": [1]}]}, "vary[0].agents[0]", "0..15"),
    ({"vary": [{"field": "theta", "agents": "some", "values": [1]}]}, "vary[0].agents", "\"all\""),
    ({"vary": [{"field": "horizon", "agents": [0], "values": [10]}]}, "vary[0].agents", "only agent fields"),
    ({"vary": []}, "vary", "at least 1 item"),
    ({"seeds": 11}, "seeds", "1..10"),
    ({"episodes": 200_000}, "episodes", "1..100000"),
    ({"vary": [{"field": "episodes", "values": [200_000]}]}, "episodes", "at most 100000"),
    ({"preset": None, "config": None}, "preset", "a team and a scenario"),
])
def test_bad_input_is_a_422_naming_the_field(client, change, field, words):
    body = {k: v for k, v in {**BODY, **change}.items() if v is not None}
    r = client.post("/api/jobs", json=body)
    assert r.status_code == 422, r.text
    err = r.json()
    assert err["field"] == field and words in err["detail"] and err["detail"].startswith(f"{field}: "), err
    assert client.get("/api/jobs").json()["count"] == 0


def test_the_openapi_document_carries_the_sweep_constraints(client):
    doc = client.get("/openapi.json").json()["components"]["schemas"]
    vary = doc["VaryIn"]["properties"]
    assert vary["field"]["enum"] == list(sweep.FIELDS)
    assert (vary["values"]["minItems"], vary["values"]["maxItems"]) == (1, sweep.MAX_VALUES)
    agents = next(a for a in vary["agents"]["anyOf"] if a.get("type") == "array")
    assert (agents["items"]["minimum"], agents["items"]["maximum"]) == (0, sweep.AGENTS_MAX - 1)
    job = doc["SweepJobCreate"]["properties"]
    assert (job["vary"]["minItems"], job["vary"]["maxItems"]) == (1, sweep.MAX_DIMS)
    assert job["seeds"]["maximum"] == sweep.MAX_SEEDS and job["kind"]["const"] == "sweep"
    limits = client.get("/api/presets").json()["limits"]  # what the composer's Sweep card reads
    assert limits["sweep_values"] == [1, sweep.MAX_VALUES] and limits["sweep_fields"] == [1, sweep.MAX_DIMS]
