"""GET/POST /api/potential: the team's potential, as `htlab potential --json` prints it."""

from __future__ import annotations

import json

import pytest
from server_helpers import train_body

from server.cli import main


def test_get_a_presets_exact_potential(client):
    r = client.get("/api/potential", params={"preset": "fig4-nh1", "trials": 40})
    assert r.status_code == 200, r.text
    b = r.json()
    assert b["method"] == "exact" and b["states"] == 25**3 and b["joint_actions"] == 27
    assert round(b["value"], 2) == 10.57 and b["start"] == "random" and b["horizon"] == 30
    assert b["simulated"]["trials"] == 40 and b["random"]["trials"] == 40
    assert b["simulated"]["potential_fraction"] == pytest.approx(1.0) and b["random"]["potential_fraction"] == 0.0
    assert set(b["starts"]) == {"random", "heavy"} and b["starts"]["heavy"]["value"] < b["value"]
    assert len(b["shared_first_by_level"]) == 5 and 0.0 <= b["shared_first"] <= 1.0


def test_heavy_and_horizon_change_the_value(client):
    heavy = client.get("/api/potential", params={"preset": "fig4-nh0", "heavy": "true", "trials": 20}).json()
    assert heavy["start"] == "heavy" and round(heavy["value"], 2) == 6.27
    short = client.get("/api/potential", params={"preset": "firefighting-classic", "horizon": 2, "trials": 20})
    assert short.json()["horizon"] == 2 and short.json()["value"] >= -4.383496  # MADP's Dec-POMDP optimum


def test_post_takes_a_train_jobs_body(client):
    body = train_body(episodes=16, preset="firefighting-classic", evaluation={"trials": 30, "horizon": 3})
    r = client.post("/api/potential", json=body)
    assert r.status_code == 200, r.text
    b = r.json()
    assert b["preset"] == "firefighting-classic" and b["horizon"] == 3 and b["trials"] == 30
    custom = {"config": {"scenario": {"houses": 2, "levels": 3, "horizon": 4},
                         "team": {"agents": [{"fire": 2, "rescue": 1}]}}, "heavy": True}
    b = client.post("/api/potential", json=custom).json()
    assert b["method"] == "exact" and b["states"] == 9**2 and b["start"] == "heavy" and b["agents"] == 1


def test_beyond_the_budget_it_is_the_labelled_heuristic(client):
    custom = {"config": {"scenario": {"houses": 5, "horizon": 4}, "team": {"agents": [{}, {}]}},
              "evaluation": {"trials": 10}}
    b = client.post("/api/potential", json=custom).json()
    assert b["method"] == "heuristic" and b["starts"] is None and b["window"] >= 1
    assert b["value"] == pytest.approx(b["simulated"]["mean"]) and "bound" in b["note"]


@pytest.mark.parametrize("params, field", [
    ({"preset": "nope"}, "preset"), ({"preset": "fig4-nh1", "horizon": 0}, "horizon"),
    ({"preset": "fig4-nh1", "trials": 0}, "trials"), ({"preset": "fig4-nh1", "heavy": "maybe"}, "heavy"),
    ({}, "preset"),
])
def test_bad_queries_are_422_naming_the_field(client, params, field):
    r = client.get("/api/potential", params=params)
    assert r.status_code == 422 and r.json()["field"] == field, r.text


def test_bad_bodies_are_422_naming_the_field(client):
    r = client.post("/api/potential", json={"preset": "fig4-nh1", "evaluation": {"trials": -1}})
    assert r.status_code == 422 and r.json()["field"] == "evaluation.trials", r.text
    r = client.post("/api/potential", json={"config": {"team": {"agents": [{}]}}})
    assert r.status_code == 422 and r.json()["field"] == "config.scenario", r.text
    r = client.post("/api/potential", json={"preset": "fig4-nh1", "bogus": 1})
    assert r.status_code == 422 and r.json()["field"] == "bogus", r.text


def test_openapi_states_the_constraints(client):
    doc = client.get("/openapi.json").json()
    assert {"get", "post"} <= set(doc["paths"]["/api/potential"])
    model = doc["components"]["schemas"]["PotentialPublic"]["properties"]
    assert model["method"]["enum"] == ["exact", "heuristic"]
    assert model["states"]["minimum"] == 1 and model["seconds"]["minimum"] == 0.0
    assert "maximum" in json.dumps(model["shared_first"])


def test_cli_prints_the_same_potential(capsys):
    assert main(["potential", "--preset", "firefighting-classic", "--horizon", "3", "--trials", "20", "--json"]) == 0
    b = json.loads(capsys.readouterr().out)
    assert b["method"] == "exact" and b["horizon"] == 3 and b["value"] >= -5.736969
    assert main(["potential", "--preset", "firefighting-classic", "--horizon", "3", "--trials", "20"]) == 0
    out = capsys.readouterr().out
    assert "exact" in out and "first decision" in out and f"{b['value']:.4f}" in out


def test_in_request_trials_are_bounded_with_the_field_named(client):
    """The potential is simulated in the request: more than 1000 trials is a 422, not a minutes-long request."""
    r = client.get("/api/potential", params={"preset": "fig4-nh1", "trials": 1001})
    assert r.status_code == 422 and r.json()["field"] == "trials", r.text
    r = client.post("/api/potential", json={"preset": "fig4-nh1", "evaluation": {"trials": 1001}})
    assert r.status_code == 422 and r.json()["field"] == "evaluation.trials", r.text
    assert r.json()["detail"].startswith("evaluation.trials: ")
