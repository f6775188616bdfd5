"""Every bad input is a 4xx with JSON {detail, field} naming the field and the allowed range; never a 500."""

from __future__ import annotations

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

T = {"kind": "train", "preset": "fig4-nh1"}


def agent(**kw):
    return {"kind": "train", "preset": "fig4-nh1", "config": {"team": {"agents": [kw]}}}


BAD = [
    # body, field, words the message must contain
    ({}, "kind", ["required"]),
    ({"kind": "fly"}, "kind", ["train, evaluate, study", "'fly'"]),
    ({"kind": "train"}, "preset", ["preset name or a config"]),
    ({**T, "episodes": 0}, "episodes", ["1..100000", "got 0"]),
    ({**T, "episodes": 100_001}, "episodes", ["1..100000"]),
    ({**T, "episodes": 2.5}, "episodes", ["integer"]),
    ({**T, "episodes": True}, "episodes", ["integer"]),
    ({**T, "episodes": "many"}, "episodes", ["integer"]),
    ({**T, "seed": -1}, "seed", ["0.."]),
    ({**T, "horizon": 501}, "horizon", ["1..500"]),
    ({**T, "reward": "money"}, "reward", ["'belief', 'system' or 'completion'"]),
    ({**T, "num_envs": 5000}, "num_envs", ["1..1024"]),
    ({**T, "tags": ["a b"]}, "tags[0]", ["must match"]),
    ({**T, "tags": ["x"] * 17}, "tags", ["at most 16"]),
    ({**T, "label": "x" * 65}, "label", ["at most 64"]),
    ({**T, "surprise": 1}, "surprise", ["unknown field"]),
    ({"kind": "train", "preset": "nope"}, "preset", ["must be one of", "got 'nope'", "fig4-nh1"]),
    (agent(fire=6), "config.team.agents[0].fire", ["0..5", "got 6"]),
    (agent(rescue=-1), "config.team.agents[0].rescue", ["0..5"]),
    (agent(sensing=1.5), "config.team.agents[0].sensing", ["integer in 0..5"]),
    (agent(comm="2x"), "config.team.agents[0].comm", ["integer in 0..5"]),
    (agent(theta=-0.1), "config.team.agents[0].theta", ["[0, 1000000]"]),
    (agent(b_th=0), "config.team.agents[0].b_th", ["(0, 1]"]),
    (agent(b_th=1.01), "config.team.agents[0].b_th", ["(0, 1]"]),
    (agent(w=2), "config.team.agents[0].w", ["[0, 1]"]),
    (agent(u=-1), "config.team.agents[0].u", ["[0, 100]"]),
    (agent(colour="red"), "config.team.agents[0].colour", ["unknown field"]),
    ({**T, "config": {"team": {"agents": []}}}, "config.team.agents", ["at least 1"]),
    ({**T, "config": {"team": {"agents": [{}] * 17}}}, "config.team.agents", ["at most 16"]),
    ({**T, "config": {"scenario": {"houses": 33}}}, "config.scenario.houses", ["1..32"]),
    ({**T, "config": {"scenario": {"auxiliary": 3}}}, "config.scenario.auxiliary", ["0..2"]),  # core cross-check
    ({**T, "config": {"scenario": {"sudden_event": 31}}}, "config.scenario.sudden_event", ["1..30"]),
    ({**T, "config": {"scenario": {"comm": {"channel": "radio"}}}}, "config.scenario.comm.channel", ["'all'"]),
    ({**T, "config": {"learner": {"hidden": [0]}}}, "config.learner.hidden[0]", ["1..1024"]),
    ({**T, "config": {"learner": {"buffer_size": 1_000_000}, "scenario": {"houses": 32, "levels": 10}}},
     "config.learner.buffer_size", ["GiB"]),
    ({**T, "episodes": 100_000, "horizon": 500}, "episodes", ["episodes x horizon"]),
    ({**T, "config": "fast"}, "config", ["object"]),
    ({"kind": "train", "config": {"team": {"agents": [{}]}}}, "config.scenario", ["required when no preset"]),
    ({**T, "evaluation": {"trials": 0}}, "evaluation.trials", ["1..100000"]),
    ({**T, "evaluation": {"deadline": 40}}, "evaluation.deadline", ["1..30"]),
    ({"kind": "evaluate"}, "run_id", ["required"]),
    ({"kind": "evaluate", "run_id": 0}, "run_id", ["integer in 1.."]),
    ({"kind": "evaluate", "run_id": 5, "trials": 100_001}, "trials", ["1..100000"]),
    ({"kind": "study"}, "study", ["either a study name or a list of configs"]),
    ({"kind": "study", "study": "fig99"}, "study", ["must be one of", "got 'fig99'", "fig4a"]),
    ({"kind": "study", "study": "fig4a", "seeds": 11}, "seeds", ["1..10"]),
    ({"kind": "study", "study": "fig4a", "configs": [{"preset": "fig4-nh1"}]}, "study", ["either"]),
    ({"kind": "study", "configs": []}, "configs", ["at least 1"]),
    ({"kind": "study", "configs": [{"preset": "fig4-nh1"}, {"preset": "fig4-nh1", "episodes": -3}]},
     "configs[1].episodes", ["1..100000"]),
    ({"kind": "study", "configs": [{"preset": "fig4-nh1", "config": {"team": {"agents": [{"fire": 9}]}}}]},
     "configs[0].config.team.agents[0].fire", ["0..5"]),
]


@pytest.mark.parametrize("body,field,words", BAD, ids=[f"{i}-{b[1]}" for i, b in enumerate(BAD)])
def test_bad_job_bodies_name_the_field(client, body, field, words):
    r = client.post("/api/jobs", json=body)
    assert r.status_code == 422, r.text
    err = r.json()
    assert set(err) == {"detail", "field"}
    assert err["field"] == field, err
    assert err["detail"].startswith(f"{field}: "), err
    assert "\n" not in err["detail"]
    for w in words:
        assert w in err["detail"], (w, err)


@pytest.mark.parametrize("content,ctype", [(b"{bad json", "application/json"), (b"[1, 2]", "application/json"),
                                           (b"kind=train", "application/x-www-form-urlencoded"), (b"", None)])
def test_non_json_or_non_object_bodies(client, content, ctype):
    r = client.post("/api/jobs", content=content, headers={"content-type": ctype} if ctype else {})
    assert r.status_code == 422 and isinstance(r.json()["detail"], str)


@pytest.mark.parametrize("url,field", [
    ("/api/jobs?status=done", "status"), ("/api/jobs?limit=0", "limit"), ("/api/jobs?limit=1001", "limit"),
    ("/api/jobs?after_id=-1", "after_id"), ("/api/jobs?kind=x", "kind"), ("/api/jobs?order=up", "order"),
    ("/api/runs?sort=colour", "sort"), ("/api/runs?offset=-1", "offset"), ("/api/runs?tag=a%20b", "tag"),
    ("/api/runs/abc", "run_id"), ("/api/runs/0", "run_id"), ("/api/runs/1/curve?after=-2", "after"),
    ("/api/runs/1/curve?window=0", "window"), ("/api/compare", "runs"), ("/api/compare?runs=", "runs"),
    ("/api/compare?runs=1,x", "runs"), ("/api/compare?runs=" + ",".join(map(str, range(1, 23))), "runs"),
    ("/api/compare.csv?runs=-1", "runs"), ("/api/studies/zero", "job_id"), ("/api/jobs/1e3", "job_id"),
])
def test_bad_query_and_path_parameters(client, url, field):
    r = client.get(url)
    assert r.status_code == 422, r.text
    assert r.json()["field"] == field and r.json()["detail"].startswith(f"{field}: ")


@pytest.mark.parametrize("url", ["/api/jobs/99", "/api/runs/99", "/api/runs/99/curve", "/api/runs/99/curve.csv",
                                 "/api/runs/99/evaluation", "/api/runs/99/evaluation.csv", "/api/compare?runs=99",
                                 "/api/compare.csv?runs=99", "/api/studies/99", "/api/studies/99/summary.csv"])
def test_unknown_ids_are_404(client, url):
    r = client.get(url)
    assert r.status_code == 404 and r.json()["field"] in ("job_id", "run_id", "runs")
    assert client.post("/api/jobs/99/cancel").status_code == 404
    assert client.delete("/api/runs/99").status_code == 404
    r = client.post("/api/jobs", json={"kind": "evaluate", "run_id": 99})
    assert r.status_code == 404 and r.json()["field"] == "run_id"


scalars = (st.none() | st.booleans() | st.integers(-10**20, 10**20) | st.floats(allow_nan=False, allow_infinity=False)
           | st.text(max_size=8))
json_values = st.recursive(scalars, lambda c: st.lists(c, max_size=3)
                           | st.dictionaries(st.text(max_size=6), c, max_size=3), max_leaves=6)
agent_fields = st.dictionaries(st.sampled_from(["fire", "rescue", "sensing", "comm", "theta", "b_th", "u", "w",
                                                "name", "x"]), json_values, max_size=4)


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(agents=st.lists(agent_fields, max_size=3), top=st.dictionaries(
    st.sampled_from(["episodes", "seed", "horizon", "reward", "num_envs", "label", "tags", "evaluation"]),
    json_values, max_size=3))
def test_any_train_body_is_2xx_or_4xx_json(client, agents, top):
    body = {"kind": "train", "preset": "fig4-nh1", **top, "config": {"team": {"agents": agents}}}
    r = client.post("/api/jobs", json=body)
    assert r.status_code in (201, 404, 409, 422), r.text
    if r.status_code != 201:
        assert isinstance(r.json()["detail"], str) and r.json()["detail"]
