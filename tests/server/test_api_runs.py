"""GET /api/runs (briefs, filters, pagination), GET /api/runs/facets and PATCH /api/runs/{id}: what a client
reads and the 422 that names the field of a bad parameter or body."""

from __future__ import annotations

import pytest

from core.experiments.configs import build_config
from storage import runs as run_sql


@pytest.fixture
def made(storage):
    """12 queued runs of three presets (horizon 10 or 30), two tags; run 1 evaluated, run 2 succeeded."""
    rows = []
    for i in range(12):
        preset = ("fig4-nh1", "fig4-nh2", "firefighting-classic")[i % 3]
        cfg = build_config(preset, None, horizon=10 if i < 6 else 30, seed=i)
        rows.append({"label": f"{preset} run {i}", "preset": preset, "tags": ["even"] if i % 2 == 0 else ["odd"],
                     "config": cfg.to_dict(), "seed": i, "code_version": "v", "episodes_total": cfg.episodes})
    ids = storage.create_job("train", {}, runs_new=rows)["run_ids"]
    with storage.db.write() as c:
        run_sql.update(c, ids[0], 1.0, status="succeeded", summary={
            "mean_score": 1.5, "score_ci95": [1.2, 1.8], "failure_rate": 0.25, "eval_trials": 40, "eval_id": 3,
            "completion_step_mean": 7.5, "score_last20": 1.1, "potential_fraction": 0.6,
            "planner_fraction": 0.8})
        run_sql.update(c, ids[1], 1.0, status="succeeded")
    return ids


def test_list_items_keep_the_run_fields_and_add_the_brief(client, made):
    res = client.get("/api/runs", params={"sort": "id"}).json()
    assert res["count"] == res["total"] == 12 and (res["limit"], res["offset"]) == (100, 0)
    first = res["items"][0]
    for k in ("id", "job_id", "label", "preset", "tags", "seed", "status", "episodes_done", "episodes_total",
              "progress", "code_version", "checkpoint_episode", "summary", "error", "created_at", "updated_at"):
        assert k in first, k  # what the runs table, compare and the tests read
    assert "config" not in first
    assert first["team"] == {"key": "f1r1s2c2-f3r2s2c2-f2r3s2c2", "name": "fig4-nh1", "size": 3,
                             "text": "3 agents · F 1·3·2 · R 1·2·3",
                             "agents": [{"fire": 1, "rescue": 1, "sensing": 2, "comm": 2, "theta": None},
                                        {"fire": 3, "rescue": 2, "sensing": 2, "comm": 2, "theta": None},
                                        {"fire": 2, "rescue": 3, "sensing": 2, "comm": 2, "theta": None}]}
    sc = first["scenario"]
    assert (sc["key"], sc["name"], sc["text"], sc["houses"], sc["horizon"], sc["rescue"], sc["channel"]) == \
        ("disaster-relief:3h:T10", "disaster-relief", "3 houses · T 10", 3, 10, True, "all")
    assert first["reward"] == "belief" and first["seed"] == 0
    assert first["evaluation"] == {"eval_id": 3, "score": 1.5, "ci95": [1.2, 1.8], "failure_rate": 0.25,
                                   "completion_step_mean": 7.5, "trials": 40, "potential_fraction": 0.6,
                                   "planner_fraction": 0.8}
    assert res["items"][1]["evaluation"] is None
    assert res["items"][2]["scenario"]["rescue"] is False  # firefighting-classic has no rescue demand


def ids_of(client, **params) -> list[int]:
    return [r["id"] for r in client.get("/api/runs", params={"sort": "id", **params}).json()["items"]]


def test_filters(client, made):
    assert ids_of(client, preset="fig4-nh2") == made[1::3]
    assert ids_of(client, tag="even") == made[0::2]
    assert ids_of(client, status="succeeded") == made[:2]
    assert ids_of(client, status="queued,succeeded") == made
    assert ids_of(client, team="f1r1s2c2-f1r1s2c2-f4r4s2c2") == made[1::3]
    assert ids_of(client, scenario="disaster-relief") == [i for k, i in enumerate(made) if k % 3 != 2]
    assert ids_of(client, scenario="disaster-relief:3h:T30") == [i for k, i in enumerate(made) if k % 3 != 2 and k >= 6]
    assert ids_of(client, q="NH2 RUN 1") == [made[1], made[10]]  # every word in the label or preset
    assert ids_of(client, q="classic", tag="odd") == [made[5], made[11]]
    assert ids_of(client, job_id=1) == made and ids_of(client, job_id=2) == []
    # a number is also a run's id: run made[4] itself, and the label "... run 5" that holds the digits too
    assert ids_of(client, q=f"#{made[4]}") == [made[4]]
    digits = str(made[4])
    assert ids_of(client, q=digits) == sorted({made[4], *(i for k, i in enumerate(made) if digits in str(k))})
    assert ids_of(client, q=f"#{made[4]} nh1") == []  # every word must match: made[4] is fig4-nh2's
    assert ids_of(client, sort="-score")[0] == made[0]


def test_ids_of_every_match(client, made):
    """GET /api/runs/ids: the same filters as the list, every matching id newest first (the Runs page's "select
    every match"), with the total; `limit` bounds it (in the OpenAPI document) and says when it cut."""
    for params in ({}, {"tag": "even"}, {"preset": "fig4-nh2", "status": "queued"}, {"q": "run 1"}, {"job_id": 2}):
        got = client.get("/api/runs/ids", params=params).json()
        want = ids_of(client, **params)[::-1]
        assert got == {"ids": want, "total": len(want), "complete": True}, params
    cut = client.get("/api/runs/ids", params={"limit": 5}).json()
    assert cut == {"ids": made[::-1][:5], "total": 12, "complete": False}
    for params, field in [({"limit": 0}, "limit"), ({"limit": 10_001}, "limit"), ({"tag": "a b"}, "tag"),
                          ({"sort": "id"}, None)]:
        r = client.get("/api/runs/ids", params=params)
        if field is None:
            assert r.status_code == 200  # an unknown parameter is ignored, as everywhere
            continue
        assert r.status_code == 422 and r.json()["field"] == field, (params, r.json())
    limit = next(p for p in client.get("/openapi.json").json()["paths"]["/api/runs/ids"]["get"]["parameters"]
                 if p["name"] == "limit")
    assert limit["schema"]["maximum"] == 10_000


def test_facets(client, made):
    f = client.get("/api/runs/facets").json()
    assert {t["key"]: t["count"] for t in f["teams"]} == {
        "f1r0s2c2-f1r0s2c2": 4, "f1r1s2c2-f1r1s2c2-f4r4s2c2": 4, "f1r1s2c2-f3r2s2c2-f2r3s2c2": 4}
    assert next(t for t in f["teams"] if t["key"].startswith("f1r0"))["text"] == "2 agents · F 1·1 · R 0·0"
    assert [(s["key"], s["count"]) for s in f["scenarios"]] == [
        ("disaster-relief:3h:T10", 4), ("disaster-relief:3h:T30", 4), ("firefighting-classic:3h:T10", 2),
        ("firefighting-classic:3h:T30", 2)]
    assert f["tags"] == [{"key": "even", "count": 6}, {"key": "odd", "count": 6}]
    assert {s["key"]: s["count"] for s in f["statuses"]} == {"queued": 10, "succeeded": 2}
    assert [p["key"] for p in f["presets"]] == ["fig4-nh1", "fig4-nh2", "firefighting-classic"]


def test_pagination_and_its_bounds(client, made):
    pages = [client.get("/api/runs", params={"sort": "-id", "limit": 5, "offset": o}).json() for o in (0, 5, 10, 15)]
    assert [r["id"] for p in pages for r in p["items"]] == made[::-1]
    assert [len(p["items"]) for p in pages] == [5, 5, 2, 0] and all(p["total"] == 12 for p in pages)
    assert client.get("/api/runs", params={"limit": 1000}).status_code == 200
    for params, field in [({"limit": 0}, "limit"), ({"limit": 1001}, "limit"), ({"offset": -1}, "offset"),
                          ({"limit": "x"}, "limit"), ({"team": "fire2"}, "team"), ({"team": "f1r1s2c2-"}, "team"),
                          ({"scenario": "a;b"}, "scenario"), ({"scenario": "x" * 97}, "scenario"),
                          ({"q": "x" * 65}, "q"), ({"tag": "a b"}, "tag"), ({"status": "done"}, "status"),
                          ({"job_id": 0}, "job_id"), ({"sort": "-colour"}, "sort"), ({"preset": "a/b"}, "preset")]:
        r = client.get("/api/runs", params=params)
        assert r.status_code == 422, params
        assert r.json()["field"] == field and r.json()["detail"].startswith(f"{field}: "), (params, r.json())


def test_every_query_parameter_is_constrained_in_the_openapi_document(client):
    params = client.get("/openapi.json").json()["paths"]["/api/runs"]["get"]["parameters"]
    assert {p["name"] for p in params} == {"status", "preset", "team", "scenario", "tag", "job_id", "q", "sort",
                                          "limit", "offset"}
    for p in params:
        s = p["schema"]
        assert p.get("description") or s.get("description"), p["name"]
        assert {"pattern", "maxLength", "enum", "maximum"} & set(s), (p["name"], s)


def test_tag_and_label_edits(client, made):
    rid = made[3]
    r = client.patch(f"/api/runs/{rid}", json={"tags": ["paper", "fig4", "paper"]})
    assert r.status_code == 200 and r.json()["tags"] == ["paper", "fig4"] and "config" in r.json()
    assert ids_of(client, tag="paper") == [rid]
    assert client.get(f"/api/runs/{rid}").json()["tags"] == ["paper", "fig4"]
    r = client.patch(f"/api/runs/{rid}", json={"label": "renamed"})
    assert r.json()["label"] == "renamed" and r.json()["tags"] == ["paper", "fig4"]
    assert client.patch(f"/api/runs/{rid}", json={"tags": []}).json()["tags"] == []
    assert client.patch(f"/api/runs/{rid}", json={}).json()["label"] == "renamed"


@pytest.mark.parametrize(("body", "field"), [
    ({"tags": ["ok", "a b"]}, "tags[1]"), ({"tags": [""]}, "tags[0]"), ({"tags": ["x" * 33]}, "tags[0]"),
    ({"tags": [f"t{i}" for i in range(17)]}, "tags"), ({"tags": "paper"}, "tags"), ({"tags": [3]}, "tags[0]"),
    ({"label": "x" * 65}, "label"), ({"colour": "red"}, "colour"), ({"tags": ["é"]}, "tags[0]")])
def test_bad_edits_are_422_naming_the_field(client, made, body, field):
    r = client.patch(f"/api/runs/{made[0]}", json=body)
    assert r.status_code == 422 and r.json()["field"] == field, r.json()
    assert r.json()["detail"].startswith(f"{field}: ")
    assert client.get(f"/api/runs/{made[0]}").json()["tags"] == ["even"]  # nothing changed


def test_edit_of_a_missing_run_is_404(client, made):
    r = client.patch("/api/runs/999", json={"tags": ["x"]})
    assert r.status_code == 404 and r.json()["field"] == "run_id"
    assert client.patch("/api/runs/0", json={"tags": ["x"]}).json()["field"] == "run_id"


def test_a_tag_edit_is_a_write_for_the_token_and_cors(storage, settings, made):
    """PATCH passes the same gates as every write: the API token, and CORS only for configured origins."""
    import dataclasses

    from server_helpers import TestClient

    from server.api.app import create_app

    lab = "https://lab.example.org"
    with TestClient(create_app(storage=storage, settings=dataclasses.replace(
            settings, cors_origins=(lab,), token="s3cret-token-for-tests"))) as c:
        assert c.patch(f"/api/runs/{made[0]}", json={"tags": ["x"]}).status_code == 401
        pre = c.options(f"/api/runs/{made[0]}", headers={
            "Origin": lab, "Access-Control-Request-Method": "PATCH",
            "Access-Control-Request-Headers": "authorization, content-type"})
        assert pre.status_code == 200 and "PATCH" in pre.headers["access-control-allow-methods"]
        auth = {"Authorization": "Bearer s3cret-token-for-tests", "Origin": lab}
        r = c.patch(f"/api/runs/{made[0]}", json={"tags": ["x"]}, headers=auth)
        assert r.status_code == 200 and r.json()["tags"] == ["x"]
        evil = c.patch(f"/api/runs/{made[0]}", json={"tags": ["y"]}, headers={**auth, "Origin": "https://evil.example"})
        assert evil.status_code == 403
    assert storage.get_run(made[0])["tags"] == ["x"]


def test_the_api_sorts_are_the_storage_sorts():
    from server.api.schemas.runs import RUN_SORTS

    assert set(RUN_SORTS) == set(run_sql.SORTS)
