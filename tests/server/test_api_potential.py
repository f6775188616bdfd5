"""GET/POST /api/potential: the team's potential, as `htlab potential --json` prints it."""

from __future__ import annotations

import json

import pytest
from server_helpers import drain, train_body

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


HEURISTIC = {"config": {"scenario": {"houses": 5, "horizon": 4}, "team": {"agents": [{}, {}]}},
             "evaluation": {"trials": 10}}


def test_beyond_the_budget_the_heuristic_is_a_job_not_a_request(client, settings):
    """5 houses is beyond the exact solver: the labelled heuristic stands in, simulated trial by trial, so a
    request refuses it (422 naming the houses, as_job "potential") and the same body as a job computes it."""
    r = client.post("/api/potential", json=HEURISTIC)
    assert r.status_code == 422, r.text
    e = r.json()
    assert e["field"] == "config.scenario.houses" and e["as_job"] == "potential"
    assert e["detail"].startswith("config.scenario.houses: 2 agents on 5 houses is beyond the exact solver")
    assert '"kind": "potential"' in e["detail"]
    job = client.post("/api/jobs", json={"kind": "potential", **HEURISTIC})
    assert job.status_code == 201, job.text
    assert job.json()["kind"] == "potential" and job.json()["run_ids"] == []
    assert drain(settings) == ["succeeded"]
    b = client.get(f"/api/jobs/{job.json()['id']}").json()["result"]
    assert b["method"] == "heuristic" and b["starts"] is None and b["window"] >= 1 and b["trials"] == 10
    assert b["value"] == pytest.approx(b["simulated"]["mean"]) and "bound" in b["note"]


def solver_work(body: dict) -> float:
    from core.evaluation.evaluate import EvalConfig, eval_params
    from core.experiments.configs import build_config
    from core.potential.exact import Problem

    cfg = build_config(body.get("preset"), body.get("config"))
    return Problem(eval_params(cfg.scenario, [cfg.team], EvalConfig(trials=1).validate(cfg.scenario))).work


def test_the_request_bound_is_the_exact_solves_work(client):
    """A request solves at most REQUEST_WORK (in the OpenAPI document): the fig4 teams and 4 agents on 3 houses
    fit; 4 houses x 3 agents (1.9e9, the ~25 s of issue 23: too big even for one of its agents, so the houses are
    named) and 5 agents on 3 houses (the team is named) do not, each a 422 with as_job, before any solving."""
    from server.api.limits import REQUEST_WORK

    four = [{"fire": 1, "rescue": 4}, {"fire": 4, "rescue": 1}, {"fire": 2, "rescue": 2}, {"fire": 3, "rescue": 3}]
    fits = [{"preset": "fig4-nh1"}, {"config": {"scenario": {"houses": 3}, "team": {"agents": four}}}]
    over = [({"config": {"scenario": {"houses": 4}, "team": {"agents": four[:3]}}}, "config.scenario.houses"),
            ({"config": {"scenario": {"houses": 3}, "team": {"agents": [*four, {"fire": 5, "rescue": 0}]}}},
             "config.team.agents")]
    for body in fits:
        assert solver_work(body) <= REQUEST_WORK
    for body, _ in over:
        assert solver_work(body) > REQUEST_WORK
    r = client.post("/api/potential", json={**fits[1], "evaluation": {"trials": 10}})
    assert r.status_code == 200 and r.json()["method"] == "exact" and r.json()["agents"] == 4, r.text
    for body, field in over:
        r = client.post("/api/potential", json={**body, "evaluation": {"trials": 10}})
        assert r.status_code == 422 and r.json()["field"] == field and r.json()["as_job"] == "potential", r.text
        assert f"more than a request computes (at most {REQUEST_WORK:.0e}" in r.json()["detail"]
    # a preset beyond it: the GET names `preset`
    r = client.get("/api/potential", params={"preset": "disaster-relief-aux", "trials": 10})
    assert r.status_code == 422 and r.json()["field"] == "preset" and r.json()["as_job"] == "potential", r.text
    doc = client.get("/openapi.json").json()
    for method in ("get", "post"):
        assert f"at most {REQUEST_WORK:.0e}" in doc["paths"]["/api/potential"][method]["description"]
    assert "as_job" in doc["components"]["schemas"]["ErrorPublic"]["properties"]


def test_a_potential_job_answers_what_the_request_does(client, settings):
    """The same body in a request and as a job: the same answer (timing and cache fields aside), and the job
    takes more trials than a request may."""
    body = {"preset": "fig4-nh1", "horizon": 8, "evaluation": {"trials": 60}}
    want = client.post("/api/potential", json=body).json()
    ids = [client.post("/api/jobs", json={"kind": "potential", **body}).json()["id"],
           client.post("/api/jobs", json={"kind": "potential", **body, "evaluation": {"trials": 2500}}).json()["id"]]
    assert drain(settings) == ["succeeded", "succeeded"]
    got, many = (client.get(f"/api/jobs/{i}").json()["result"] for i in ids)
    volatile = {"seconds", "cpu_seconds", "cached"}
    assert {k: v for k, v in got.items() if k not in volatile} == {k: v for k, v in want.items() if k not in volatile}
    assert many["trials"] == 2500 and many["simulated"]["trials"] == 2500 and many["value"] == want["value"]
    r = client.post("/api/jobs", json={"kind": "potential", "preset": "fig4-nh1", "evaluation": {"trials": 0}})
    assert r.status_code == 422 and r.json()["field"] == "evaluation.trials", r.text
    r = client.post("/api/jobs", json={"kind": "potential", "config": {"team": {"agents": [{}]}}})
    assert r.status_code == 422 and r.json()["field"] == "config.scenario", r.text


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
    """The potential is simulated in the request: more than 1000 trials is a 422, not a minutes-long request
    (both bounds in the OpenAPI document)."""
    r = client.get("/api/potential", params={"preset": "fig4-nh1", "trials": 1001})
    assert r.status_code == 422 and r.json()["field"] == "trials", r.text
    r = client.post("/api/potential", json={"preset": "fig4-nh1", "evaluation": {"trials": 1001}})
    assert r.status_code == 422 and r.json()["field"] == "evaluation.trials", r.text
    assert r.json()["detail"].startswith("evaluation.trials: ")
    doc = client.get("/openapi.json").json()
    get = next(p for p in doc["paths"]["/api/potential"]["get"]["parameters"] if p["name"] == "trials")
    assert get["schema"]["maximum"] == 1000
    assert doc["components"]["schemas"]["RequestEvaluationIn"]["properties"]["trials"]["maximum"] == 1000
