"""Design search jobs (kind "search"): a small one to the end through the API, its results and CSVs,
the preview, and bad input answered with a 4xx naming the field."""

from __future__ import annotations

import pytest
from server_helpers import FAST, assert_revalidated, drain, parse_csv

from core.experiments.search_space import SearchSpace

SMALL = {"kind": "search", "team_size": 2, "ranges": {"fire": [0, 3], "rescue": [0, 3]},
         "budget": {"mean": {"fire": 1.5, "rescue": 1.5}}, "horizon": 5, "top": 2, "random": 1, "seeds": 2,
         "episodes": 16, "trials": 20, "rungs": 2, "learner": FAST["learner"]}


def test_preview_counts_without_solving(client):
    r = client.post("/api/searches/preview", json={k: v for k, v in SMALL.items() if k != "kind"})
    assert r.status_code == 200, r.text
    p = r.json()
    space = SearchSpace.from_dict({k: v for k, v in SMALL.items() if k != "kind"})
    assert p["admissible"] == len(list(space.enumerate())) == 8
    assert p["mode"] == "enumerated" and p["potential"] == "exact" and p["candidates"] == 3
    assert [(g["seeds"], g["episodes"], g["candidates"]) for g in p["rungs"]] == [(1, 8, 3), (2, 16, 1)]
    assert p["space"]["fixed"] == {"sensing": 2, "comm": 2}


def test_small_search_runs_to_the_end(client, settings):
    r = client.post("/api/jobs", json=SMALL)
    assert r.status_code in (200, 201), r.text
    jid = r.json()["id"]
    assert drain(settings) == ["succeeded"]
    job = client.get(f"/api/jobs/{jid}").json()
    res = client.get(f"/api/searches/{jid}").json()["results"]
    ranked = res["ranked"]
    assert len(ranked) == 8 and res["stage_one"]["admissible"] == 8
    pots = [t["potential"] for t in ranked]
    assert pots == sorted(pots, reverse=True)
    trained = [t for t in ranked if t["stage"]]
    assert len(trained) == 3 and sum(t["selected"] == "top" for t in trained) == 2
    assert [t["rank"] for t in ranked if t["selected"] == "top"] == [1, 2]
    assert sum(t["stage"] == 2 for t in trained) == 1  # 3 // eta = 1 goes on
    best = next(t for t in trained if t["stage"] == 2)
    assert best["rung_scores"][0] == max(t["rung_scores"][0] for t in trained)  # halving kept the best
    assert best["seeds"] == 2 and best["episodes"] == 16 and len(best["score_ci95"]) == 2
    # every run the search trained belongs to the job: 3 candidates x 1 seed, then 1 x 2 seeds
    run_ids = [i for t in trained for ids in t["run_ids"] for i in ids]
    assert sorted(run_ids) == sorted(job["run_ids"]) and len(run_ids) == 5
    assert job["episodes_done"] == job["episodes_total"] == 3 * 8 + 2 * 16  # every rung's runs, counted once
    runs = [client.get(f"/api/runs/{i}").json() for i in run_ids]
    assert all(x["status"] == "succeeded" for x in runs)
    assert len(res["scatter"]["points"]) == 3 and res["pareto"]["front"]
    rows = parse_csv(client.get(f"/api/searches/{jid}/ranked.csv").text)
    assert [int(x["rank"]) for x in rows] == list(range(1, 9))
    assert len(parse_csv(client.get(f"/api/searches/{jid}/scatter.csv").text)) == 3
    pareto = parse_csv(client.get(f"/api/searches/{jid}/pareto.csv").text)
    assert {int(x["rank"]) for x in pareto if x["pareto"] == "true"} == set(res["pareto"]["front"])
    assert_revalidated(client, f"/api/searches/{jid}", f"/api/searches/{jid}/ranked.csv")


@pytest.mark.parametrize("change,field", [
    ({"colour": 1}, "colour"),
    ({"budget": {"mean": {"fire": 5, "rescue": 1.5}}, "ranges": {"fire": [0, 3], "rescue": [0, 3]}}, "budget"),
    ({"budget": {"cost": {"fire": [1, 2, 3, 4, 5, 6]}, "total": 1.5}}, "budget"),
    ({"ranges": {"fire": [0, 7], "rescue": [0, 3]}}, "ranges.fire[1]"),
    ({"ranges": {"fire": [3, 1], "rescue": [0, 3]}}, "ranges.fire"),
    ({"ranges": {"fire": [0, 3], "colour": [0, 1]}}, "ranges.colour"),
    ({"budget": {"mean": {"fire": 1.2}}}, "budget.mean.fire"),
    ({"budget": {}}, "budget"),
    ({"team_size": 0}, "team_size"),
    ({"top": 0}, "top"),
    ({"decision": {"theta_agents": 3}}, "decision.theta_agents"),
])
def test_bad_input_is_a_4xx_naming_the_field(client, change, field):
    body = {**SMALL, **change}
    for url, b in (("/api/jobs", body), ("/api/searches/preview", {k: v for k, v in body.items() if k != "kind"})):
        r = client.post(url, json=b)
        assert 400 <= r.status_code < 500, (url, r.text)
        assert r.json()["field"] == field, (url, r.json())
        assert r.json()["detail"].startswith(field), r.json()


def test_unknown_search_is_404(client):
    assert client.get("/api/searches/999").status_code == 404
    assert client.get("/api/searches/999/ranked.csv").status_code == 404


def test_schema_documents_the_constraints(client):
    doc = client.get("/openapi.json").json()
    s = doc["components"]["schemas"]["SearchJobCreate"]["properties"]
    assert s["team_size"]["maximum"] == 16 and s["team_size"]["minimum"] == 1
    top = s["top"]["anyOf"][0]
    assert top["minimum"] == 1 and top["maximum"] == 64
    assert "SearchJobCreate" in str(doc["paths"]["/api/jobs"]["post"]["requestBody"])


def test_a_requeued_search_reuses_its_runs_and_ends_the_same(client, settings, storage):
    """Stopped after its first rung (a shutdown), the search plans the same rungs again on its next attempt:
    the first rung's runs and evaluations are reused, nothing is trained twice, the summary is the same."""
    import os

    from server.jobs.context import Interrupted, StorageContext
    from server.jobs.run_search import run
    from server.jobs.units import run_units

    ref_id = client.post("/api/jobs", json=SMALL).json()["id"]
    assert drain(settings) == ["succeeded"]
    jid = client.post("/api/jobs", json=SMALL).json()["id"]
    job = storage.claim_job("test", os.getpid())
    calls = []

    def first_rung_only(ctx):
        if calls:
            raise Interrupted("shutting down")
        calls.append(1)
        return run_units(ctx)

    with pytest.raises(Interrupted):
        run(StorageContext(storage, job, settings), units=first_rung_only)
    before = storage.get_job(jid)["run_ids"]
    assert len(before) == 5  # rung 1's 3 candidates x 1 seed, and rung 2's 2 seeds added before it was stopped
    evaluated = {e["run_id"]: e["id"] for e in storage.evaluations_for_job(jid)}
    storage.requeue_job(jid, job["attempts"], "test: shutdown")
    assert drain(settings) == ["succeeded"]
    job = storage.get_job(jid)
    assert job["run_ids"] == before  # the same runs: none added twice
    assert all(storage.get_run(r)["status"] == "succeeded" for r in before)
    again = {e["run_id"]: e["id"] for e in storage.evaluations_for_job(jid)}
    assert all(again[r] == e for r, e in evaluated.items())  # the first rung's evaluations were kept
    got, ref = (client.get(f"/api/searches/{i}").json()["results"] for i in (jid, ref_id))
    strip = lambda res: [{k: v for k, v in r.items() if k != "run_ids"} for r in res["ranked"]]  # noqa: E731
    assert strip(got) == strip(ref) and got["scatter"] == ref["scatter"]


def test_cancel_stops_stage_one(client, settings, storage):
    import os

    from server.jobs.context import Cancelled, StorageContext
    from server.jobs.run_search import run

    jid = client.post("/api/jobs", json=SMALL).json()["id"]
    job = storage.claim_job("test", os.getpid())
    assert client.post(f"/api/jobs/{jid}/cancel").status_code == 200
    with pytest.raises(Cancelled):  # at the first potential's progress report
        run(StorageContext(storage, job, settings))
    assert storage.get_job(jid)["run_ids"] == [] and storage.get_study(jid) is None
