"""GET /api/health, /api/presets, /api/model, the frontend, plotly.js and OpenAPI."""

from __future__ import annotations

import json

from core.learning.config import DEFAULT_LEARNER, LEARNER_COSTS, LEARNERS
from core.model.table_views import model_json
from core.spec.presets import PRESETS
from storage import SCHEMA_VERSION


def test_health(client):
    r = client.get("/api/health")
    assert r.status_code == 200
    body = r.json()
    assert body["status"] == "ok" and body["schema_version"] == SCHEMA_VERSION
    assert body["jobs"] == {"queued": 0, "running": 0, "succeeded": 0, "failed": 0, "cancelled": 0}


def test_presets_list_teams_scenarios_studies_and_limits(client):
    body = client.get("/api/presets").json()
    teams = {t["name"]: t for t in body["teams"]}
    assert "fig4-nh1" in teams and teams["fig4-nh1"]["agents"] == 3
    assert len(teams["fig4-nh1"]["team"]["agents"]) == 3
    assert {s["name"] for s in body["scenarios"]} >= {"disaster-relief", "firefighting-classic"}
    studies = {s["name"]: s for s in body["studies"]}
    assert "fig4a" in studies and studies["fig4a"]["title"]
    assert body["limits"]["capability"] == [0, 5] and body["limits"]["episodes"][1] == 100_000
    assert body["defaults"]["learner"]["num_envs"] >= 1
    learners = {x["name"]: x for x in body["learners"]}
    assert set(learners) == set(LEARNERS) and [k for k, x in learners.items() if x["default"]] == [DEFAULT_LEARNER]
    assert body["defaults"]["learner_name"] == DEFAULT_LEARNER
    assert {k: x["cost"] for k, x in learners.items()} == LEARNER_COSTS and learners["paper"]["cost"] == 1.0


def test_model_tables_of_a_preset(client):
    r = client.get("/api/model", params={"preset": "fig4-nh1"})
    assert r.status_code == 200, r.text
    data = r.json()
    assert set(data) == {"transition", "observation", "communication", "initial", "scenario"}
    # what `htlab model --preset fig4-nh1 --json` prints: its scenario's tables for its three agents
    p = PRESETS["fig4-nh1"]
    assert data == json.loads(json.dumps(model_json(p.scenario, p.team.n)))
    assert data["scenario"]["houses"] == p.scenario.houses == 3
    r = client.get("/api/model", params={"preset": "nope"})
    assert r.status_code == 422 and r.json()["field"] == "preset" and "fig4-nh1" in r.json()["detail"]
    r = client.get("/api/model")
    assert r.status_code == 422 and r.json() == {"detail": "preset: required", "field": "preset"}


def test_frontend_plotly_and_docs(client):
    r = client.get("/")
    assert r.status_code == 200 and "text/html" in r.headers["content-type"]
    r = client.get("/static/plotly.min.js")
    assert r.status_code == 200 and "javascript" in r.headers["content-type"] and len(r.content) > 100_000
    assert client.get("/docs").status_code == 200
    paths = client.get("/openapi.json").json()["paths"]
    for p in ["/api/health", "/api/presets", "/api/model", "/api/jobs", "/api/jobs/{job_id}",
              "/api/jobs/{job_id}/cancel", "/api/runs", "/api/runs/{run_id}", "/api/runs/{run_id}/curve",
              "/api/runs/{run_id}/curve.csv", "/api/runs/{run_id}/evaluation", "/api/runs/{run_id}/evaluation.csv",
              "/api/compare", "/api/compare.csv", "/api/studies", "/api/studies/{job_id}",
              "/api/studies/{job_id}/summary.csv"]:
        assert p in paths, p


def test_unknown_api_paths_are_json_404(client):
    for method, path in [("GET", "/api/nope"), ("POST", "/api/runs/1/nope"), ("GET", "/api")]:
        r = client.request(method, path)
        assert r.status_code == 404 and r.json()["detail"].startswith("not found")
    r = client.put("/api/jobs")
    assert r.status_code == 405 and r.json()["detail"] == "method PUT not allowed on /api/jobs"


def test_a_read_only_database_gives_503_not_500(client, storage, monkeypatch):
    import sqlite3

    def readonly(*a, **k):
        raise sqlite3.OperationalError("attempt to write a readonly database")

    monkeypatch.setattr(storage, "create_job", readonly)
    r = client.post("/api/jobs", json={"kind": "train", "preset": "fig4-nh1", "episodes": 8})
    assert r.status_code == 503 and "readonly" in r.json()["detail"]
    assert client.get("/api/health").status_code == 200  # reads still work
