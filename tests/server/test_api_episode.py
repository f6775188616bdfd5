"""GET /api/runs/{id}/episode: the replay of one evaluation trial, equal to that trial's row."""

from __future__ import annotations

import numpy as np
import pytest
from server_helpers import drain, train_body


@pytest.fixture
def evaluated(client, settings):
    r = client.post("/api/jobs", json=train_body(episodes=16, evaluation={"trials": 10}))
    assert r.status_code == 201, r.text
    assert drain(settings) == ["succeeded"]
    return client.get("/api/runs").json()["items"][0]["id"]


@pytest.mark.parametrize("policy", ["team", "stay", "random", "worst"])
def test_episode_is_the_evaluation_trial(client, evaluated, policy):
    rid = evaluated
    ev = client.get(f"/api/runs/{rid}/evaluation").json()
    rows = ev["trials"] if policy == "team" else ev["baseline_trials"][policy]
    for trial in (0, 9):
        ep = client.get(f"/api/runs/{rid}/episode", params={"trial": trial, "policy": policy})
        assert ep.status_code == 200, ep.text
        body = ep.json()
        assert body["policy"] == policy and body["trial"] == trial
        assert len(body["steps"]) == body["horizon"] + 1
        assert body["score"] == pytest.approx(rows[trial]["score"], abs=1e-9)
        assert body["completion_step"] == rows[trial]["completion_step"]
        b = np.array(body["steps"][-1]["beliefs"])
        assert np.allclose(b.sum(-1), 1.0, atol=1e-3)
        msgs = body["steps"][1]["messages"]
        assert all(m["outcome"] in ("intact", "corrupted", "lost") and "from" in m for row in msgs for m in row)


def test_same_trial_same_start_for_every_policy(client, evaluated):
    starts = [client.get(f"/api/runs/{evaluated}/episode", params={"trial": 4, "policy": p}).json()["steps"][0]
              ["levels"] for p in ("team", "stay", "random")]
    assert starts[0] == starts[1] == starts[2]


def test_bad_requests_name_the_field(client, evaluated):
    rid = evaluated
    r = client.get(f"/api/runs/{rid}/episode", params={"trial": 10})
    assert r.status_code == 422 and r.json()["field"] == "trial" and "0..9" in r.json()["detail"]
    r = client.get(f"/api/runs/{rid}/episode", params={"policy": "best"})
    assert r.status_code == 422 and r.json()["field"] == "policy"
    r = client.get("/api/runs/999/episode")
    assert r.status_code == 404 and r.json()["field"] == "run_id"
    r = client.get(f"/api/runs/{rid}/episode", params={"eval_id": 999})
    assert r.status_code == 404 and r.json()["field"] == "eval_id"


def test_a_run_without_evaluation_is_409(client, settings):
    assert client.post("/api/jobs", json=train_body(episodes=16)).status_code == 201
    drain(settings)
    rid = client.get("/api/runs").json()["items"][0]["id"]
    r = client.get(f"/api/runs/{rid}/episode")
    assert r.status_code == 409 and r.json()["field"] == "run_id"


def test_one_trial_of_the_evaluation_is_its_rows_alone(client, evaluated):
    """The replay's read: ?trial=N gives trial N's row of the team and of every baseline, the summary and the
    protocol (whose `trials` counts every trial), without the other rows."""
    full = client.get(f"/api/runs/{evaluated}/evaluation").json()
    for trial in (0, 3, 9):
        one = client.get(f"/api/runs/{evaluated}/evaluation", params={"trial": trial}).json()
        assert one["protocol"] == full["protocol"] and one["protocol"]["trials"] == 10
        assert one["summary"] == full["summary"] and one["eval_id"] == full["eval_id"]
        assert one["trials"] == [full["trials"][trial]]
        assert set(one["baseline_trials"]) == set(full["baseline_trials"])
        for k, rows in full["baseline_trials"].items():
            assert one["baseline_trials"][k] == [rows[trial]], k
    beyond = client.get(f"/api/runs/{evaluated}/evaluation", params={"trial": 10}).json()
    assert beyond["trials"] == [] and beyond["protocol"]["trials"] == 10  # none there; the count still told
    r = client.get(f"/api/runs/{evaluated}/evaluation", params={"trial": -1})
    assert r.status_code == 422 and r.json()["field"] == "trial"


@pytest.mark.parametrize("policy", ["optimum", "planner"])
def test_a_replay_solves_in_the_request_only_within_the_bound(client, evaluated, monkeypatch, policy):
    """Beyond REQUEST_WORK the optimum's and the planner's replay is a 422 naming policy, unless this process
    already holds the solution (the planner: its tables); then it is the evaluation's trial."""
    from core.potential import exact, planner
    from server.api import limits

    rid = evaluated
    monkeypatch.setattr(limits, "REQUEST_WORK", 1)  # every exact solve is then more than a request computes
    monkeypatch.setattr(exact, "_SOLVED", {})
    monkeypatch.setattr(planner, "_TABLES", {})
    r = client.get(f"/api/runs/{rid}/episode", params={"trial": 3, "policy": policy})
    assert r.status_code == 422 and r.json()["field"] == "policy" and "at most 1e+00" in r.json()["detail"], r.text
    assert client.get(f"/api/runs/{rid}/episode", params={"trial": 3, "policy": "stay"}).status_code == 200
    monkeypatch.setattr(limits, "REQUEST_WORK", 10**12)
    ep = client.get(f"/api/runs/{rid}/episode", params={"trial": 3, "policy": policy})  # solves, and keeps it
    assert ep.status_code == 200, ep.text
    monkeypatch.setattr(limits, "REQUEST_WORK", 1)
    again = client.get(f"/api/runs/{rid}/episode", params={"trial": 3, "policy": policy})
    assert again.status_code == 200 and again.json() == ep.json()
    row = client.get(f"/api/runs/{rid}/evaluation", params={"trial": 3}).json()
    assert ep.json()["score"] == pytest.approx(row["baseline_trials"][policy][0]["score"], abs=1e-9)
