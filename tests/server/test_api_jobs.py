"""Jobs through the API, executed in-process by `drain()` (the code a worker process runs):
train, evaluate, study (named and config list), cancel, runs, curves, evaluations, compare, CSVs."""

from __future__ import annotations

import math

import pytest
from server_helpers import drain, num, parse_csv, train_body

from core.evaluation.evaluate import ALL_BASELINES

JOB_FIELDS = {"id", "kind", "status", "progress", "run_id", "run_ids", "error", "pid", "created_at", "started_at",
              "finished_at", "episodes_done", "episodes_total", "elapsed", "eta"}


def trailing(x: list[float], window: int) -> tuple[list[float], list[float]]:
    """Mean and population std of the last `window` values at each point, by a plain loop (the expected
    values; the server's are core.stats.rolling's running sums)."""
    means, stds = [], []
    for i in range(len(x)):
        w = x[max(0, i - window + 1): i + 1]
        mu = sum(w) / len(w)
        means.append(mu)
        stds.append(math.sqrt(sum((v - mu) ** 2 for v in w) / len(w)))
    return means, stds


def close(a, b, tol=1e-12):
    return (a is None and b is None) or (a is not None and b is not None and math.isclose(a, b, rel_tol=tol,
                                                                                          abs_tol=tol))


@pytest.fixture
def trained(client, settings):
    """Two trained and evaluated runs (fig4-nh1, fig4-nh2), 24 episodes each."""
    ids = []
    for preset, seed in (("fig4-nh1", 0), ("fig4-nh2", 1)):
        r = client.post("/api/jobs", json=train_body(24, preset, seed=seed, tags=["demo"],
                                                     evaluation={"trials": 40}))
        assert r.status_code == 201, r.text
        ids.append(r.json()["run_id"])
    assert drain(settings) == ["succeeded", "succeeded"]
    return ids


def test_submit_returns_the_queued_job(client):
    r = client.post("/api/jobs", json=train_body(16, seed=3, label="mine"))
    assert r.status_code == 201
    job = r.json()
    assert set(job) >= JOB_FIELDS
    assert job["kind"] == "train" and job["status"] == "queued" and job["progress"] == 0.0
    assert job["episodes_total"] == 16 and job["pid"] is None and job["started_at"] is None
    assert job["created_at"].endswith("Z") and job["run_ids"] == [job["run_id"]]
    run = client.get(f"/api/runs/{job['run_id']}").json()
    assert run["status"] == "queued" and run["label"] == "mine" and run["seed"] == 3
    assert run["config"]["episodes"] == 16 and run["config"]["learner"]["hidden"] == [16]
    assert client.get(f"/api/jobs/{job['id']}").json()["id"] == job["id"]
    listed = client.get("/api/jobs", params={"status": "queued,running"}).json()
    assert listed["count"] == 1 and listed["items"][0]["id"] == job["id"]
    assert client.get("/api/jobs", params={"status": "failed"}).json()["count"] == 0
    assert client.get("/api/jobs", params={"after_id": job["id"]}).json()["count"] == 0


def test_train_job_runs_and_records_everything(client, trained):
    jobs = client.get("/api/jobs", params={"order": "asc"}).json()["items"]
    assert [j["status"] for j in jobs] == ["succeeded", "succeeded"]
    assert jobs[0]["progress"] == 1.0 and jobs[0]["episodes_done"] == 24 and jobs[0]["elapsed"] > 0
    assert jobs[0]["pid"] is None and jobs[0]["finished_at"] and jobs[0]["eta"] is None
    run = client.get(f"/api/runs/{trained[0]}").json()
    assert run["status"] == "succeeded" and run["episodes_done"] == 24 and run["checkpoint_episode"] == 24
    s = run["summary"]
    assert {"score_last20", "mean_score", "failure_rate", "score_ci95", "eval_id"} <= set(s)
    assert run["code_version"] and run["config"]["seed"] == 0
    assert len(run["evaluations"]) == 1 and run["evaluations"][0]["protocol"]["trials"] == 40


def test_runs_list_filters_and_sorts(client, trained):
    assert client.get("/api/runs").json()["count"] == 2
    assert [r["id"] for r in client.get("/api/runs", params={"preset": "fig4-nh2"}).json()["items"]] == [trained[1]]
    assert client.get("/api/runs", params={"tag": "demo"}).json()["count"] == 2
    assert client.get("/api/runs", params={"tag": "other"}).json()["count"] == 0
    assert client.get("/api/runs", params={"status": "running"}).json()["count"] == 0
    by_score = client.get("/api/runs", params={"sort": "-score"}).json()["items"]
    scores = [r["summary"]["mean_score"] for r in by_score]
    assert scores == sorted(scores, reverse=True)
    page = client.get("/api/runs", params={"sort": "id", "limit": 1, "offset": 1}).json()
    assert page["count"] == 2 and [r["id"] for r in page["items"]] == [trained[1]]


def test_curve_json_polling_and_csv_agree(client, trained):
    rid = trained[0]
    full = client.get(f"/api/runs/{rid}/curve").json()
    pts = full["points"]
    assert [p["episode"] for p in pts] == list(range(24)) and full["last_episode"] == 23
    m, s = trailing([p["system_score"] for p in pts], 20)
    for p, a, b in zip(pts, m, s, strict=True):
        assert close(p["system_score_mean"], a, 1e-9) and close(p["system_score_std"], b, 1e-9)
    newer = client.get(f"/api/runs/{rid}/curve", params={"after": 17}).json()
    assert [p["episode"] for p in newer["points"]] == list(range(18, 24))
    assert newer["points"] == pts[18:]  # rolling stats see the earlier points too
    assert client.get(f"/api/runs/{rid}/curve", params={"after": 23}).json()["points"] == []
    page = client.get(f"/api/runs/{rid}/curve", params={"after": 4, "limit": 3}).json()
    assert page["points"] == pts[5:8] and page["last_episode"] == 7
    w5 = client.get(f"/api/runs/{rid}/curve", params={"window": 5, "after": 10}).json()["points"]
    m5, _ = trailing([p["system_score"] for p in pts], 5)
    assert close(w5[0]["system_score_mean"], m5[11], 1e-9)

    r = client.get(f"/api/runs/{rid}/curve.csv")
    assert r.status_code == 200 and r.headers["content-type"].startswith("text/csv")
    assert f"htlab-run{rid}-" in r.headers["content-disposition"] and "curve.csv" in r.headers["content-disposition"]
    rows = parse_csv(r.text)
    assert list(rows[0]) == ["episode", "system_score", "belief_reward", "belief_reward_a0", "belief_reward_a1",
                             "belief_reward_a2", "epsilon", "system_score_mean20", "system_score_std20",
                             "belief_reward_mean20", "belief_reward_std20"]
    assert len(rows) == len(pts)
    for row, p in zip(rows, pts, strict=True):
        assert int(row["episode"]) == p["episode"]
        assert num(row["system_score"]) == p["system_score"] and num(row["belief_reward"]) == p["belief_reward"]
        assert num(row["belief_reward_a1"]) == p["agent_belief_rewards"][1]
        assert close(num(row["system_score_mean20"]), p["system_score_mean"])
        assert close(num(row["belief_reward_std20"]), p["belief_reward_std"])


def test_evaluation_json_and_csv_agree(client, trained):
    rid = trained[0]
    ev = client.get(f"/api/runs/{rid}/evaluation").json()
    assert ev["protocol"]["trials"] == 40 and len(ev["trials"]) == 40
    assert set(ev["baseline_trials"]) == set(ALL_BASELINES)  # random, stay, worst and the optimum
    team = ev["summary"]["team"]
    assert close(team["mean"], sum(t["score"] for t in ev["trials"]) / 40, 1e-9)
    assert close(team["failure_rate"], sum(t["failed"] for t in ev["trials"]) / 40)
    assert set(ev["summary"]["baselines"]) == set(ALL_BASELINES)
    r = client.get(f"/api/runs/{rid}/evaluation.csv")
    assert f'filename="htlab-run{rid}-eval{ev["eval_id"]}-trials.csv"' in r.headers["content-disposition"]
    rows = parse_csv(r.text)
    assert list(rows[0]) == ["policy", "trial", "score", "completion_step", "failed", "completion_score"]
    assert len(rows) == (1 + len(ALL_BASELINES)) * 40  # the team and each baseline
    team_rows = [x for x in rows if x["policy"] == "team"]
    for row, t in zip(team_rows, ev["trials"], strict=True):
        assert int(row["trial"]) == t["trial"] and num(row["score"]) == t["score"]
        assert num(row["completion_score"]) == t["completion_score"]
        assert (row["completion_step"] == "" and t["completion_step"] is None) or \
            int(row["completion_step"]) == t["completion_step"]
        assert row["failed"] == ("true" if t["failed"] else "false")
    stay = [x for x in rows if x["policy"] == "stay"]
    assert [num(x["score"]) for x in stay] == [t["score"] for t in ev["baseline_trials"]["stay"]]


def test_compare_aligns_curves_and_csv_matches(client, trained):
    a, b = trained
    cmp = client.get("/api/compare", params={"runs": f"{a},{b}"}).json()
    assert cmp["episode"] == list(range(24)) and [s["run_id"] for s in cmp["series"]] == [a, b]
    curve_a = client.get(f"/api/runs/{a}/curve").json()["points"]
    assert cmp["series"][0]["system_score"] == [p["system_score"] for p in curve_a]
    assert cmp["evaluations"][str(b)]["team"]["trials"] == 40
    assert [r["id"] for r in cmp["runs"]] == [a, b]
    r = client.get("/api/compare.csv", params={"runs": f"{a},{b}"})
    assert f'filename="htlab-compare-runs-{a}-{b}.csv"' in r.headers["content-disposition"]
    rows = parse_csv(r.text)
    assert len(rows) == 24 and list(rows[0])[:3] == ["episode", f"run{a}_system_score", f"run{a}_system_score_mean20"]
    for i, row in enumerate(rows):
        assert int(row["episode"]) == cmp["episode"][i]
        for s in cmp["series"]:
            assert num(row[f"run{s['run_id']}_system_score"]) == s["system_score"][i]
            assert close(num(row[f"run{s['run_id']}_belief_reward_mean20"]), s["belief_reward_mean"][i])


def test_compare_aligns_runs_of_different_lengths(client, settings):
    for n in (16, 8):
        client.post("/api/jobs", json=train_body(n))
    drain(settings)
    cmp = client.get("/api/compare", params={"runs": "1,2"}).json()
    assert cmp["episode"] == list(range(16))
    assert cmp["series"][1]["system_score"][8:] == [None] * 8
    rows = parse_csv(client.get("/api/compare.csv", params={"runs": "1,2"}).text)
    assert rows[-1]["run2_system_score"] == "" and rows[-1]["run1_system_score"] != ""


def test_evaluate_job_adds_an_evaluation(client, trained, settings):
    rid = trained[0]
    first_id = client.get(f"/api/runs/{rid}").json()["evaluations"][0]["eval_id"]
    r = client.post("/api/jobs", json={"kind": "evaluate", "run_id": rid, "trials": 30, "sudden_event": 10,
                                       "deadline": 30, "heavy": True})
    assert r.status_code == 201 and r.json()["run_id"] == rid and r.json()["episodes_total"] == 0
    assert drain(settings) == ["succeeded"]
    job = client.get(f"/api/jobs/{r.json()['id']}").json()
    eval_id = job["result"]["eval_id"]
    ev = client.get(f"/api/runs/{rid}/evaluation").json()
    assert ev["eval_id"] == eval_id and ev["protocol"]["sudden_event"] == 10 and ev["protocol"]["heavy"] is True
    assert len(ev["trials"]) == 30
    first = client.get(f"/api/runs/{rid}/evaluation", params={"eval_id": first_id})
    assert first.status_code == 200 and len(first.json()["trials"]) == 40
    assert client.get(f"/api/runs/{rid}/evaluation", params={"eval_id": 999}).status_code == 404
    other = client.get(f"/api/runs/{trained[1]}").json()["evaluations"][0]["eval_id"]
    assert client.get(f"/api/runs/{rid}/evaluation", params={"eval_id": other}).status_code == 404
    assert len(client.get(f"/api/runs/{rid}").json()["evaluations"]) == 2


def test_evaluate_needs_a_trained_run(client, settings):
    rid = client.post("/api/jobs", json=train_body(8)).json()["run_id"]
    r = client.post("/api/jobs", json={"kind": "evaluate", "run_id": rid})
    assert r.status_code == 409 and r.json()["field"] == "run_id" and "not trained" in r.json()["detail"]
    assert client.get(f"/api/runs/{rid}/evaluation").status_code == 404


def test_delete_run(client, trained, settings):
    rid = trained[0]
    job = client.post("/api/jobs", json={"kind": "evaluate", "run_id": rid, "trials": 10}).json()
    r = client.delete(f"/api/runs/{rid}")
    assert r.status_code == 409 and "in use by job" in r.json()["detail"]
    client.post(f"/api/jobs/{job['id']}/cancel")
    assert settings.run_dir(rid).is_dir()
    assert client.delete(f"/api/runs/{rid}").status_code == 204
    assert not settings.run_dir(rid).exists()
    for url in (f"/api/runs/{rid}", f"/api/runs/{rid}/curve", f"/api/runs/{rid}/evaluation"):
        assert client.get(url).status_code == 404
    assert client.get("/api/runs").json()["count"] == 1
    assert client.delete(f"/api/runs/{rid}").status_code == 404


def test_cancel_queued_and_running_jobs(client, settings, storage):
    queued = client.post("/api/jobs", json=train_body(16)).json()
    r = client.post(f"/api/jobs/{queued['id']}/cancel")
    assert r.status_code == 200 and r.json()["status"] == "cancelled" and r.json()["cancel_requested"]
    assert client.get(f"/api/runs/{queued['run_id']}").json()["status"] == "cancelled"
    running = client.post("/api/jobs", json=train_body(64)).json()
    storage.claim_job("someone", 1)  # as if a worker had it: cancel only flags it
    r = client.post(f"/api/jobs/{running['id']}/cancel").json()
    assert r["status"] == "running" and r["cancel_requested"] and r["pid"] == 1
    storage.recover_job(running["id"], "test", count_attempt=False)  # a cancelled job is not requeued
    assert client.get(f"/api/jobs/{running['id']}").json()["status"] == "cancelled"
    again = client.post(f"/api/jobs/{running['id']}/cancel").json()
    assert again["status"] == "cancelled"


def test_a_worker_honours_cancel_at_the_next_round(client, settings, storage, monkeypatch):
    from server.jobs import units

    job = client.post("/api/jobs", json=train_body(64)).json()
    calls = []
    real = units.Progress.report

    def report(self, phase, **kw):
        calls.append(phase)
        if len(calls) == 2:  # after the first round: the user presses cancel
            client.post(f"/api/jobs/{job['id']}/cancel")
        return real(self, phase, **kw)

    monkeypatch.setattr(units.Progress, "report", report)
    assert drain(settings) == ["cancelled"]
    got = client.get(f"/api/jobs/{job['id']}").json()
    assert got["status"] == "cancelled" and got["episodes_done"] < 64
    run = client.get(f"/api/runs/{job['run_id']}").json()
    assert run["status"] == "cancelled" and 0 < run["episodes_done"] < 64
    assert len(client.get(f"/api/runs/{job['run_id']}/curve").json()["points"]) == run["episodes_done"]


def test_failing_job_reports_a_one_line_error(client, settings, monkeypatch):
    from server.jobs import units

    def boom(*a, **k):
        raise RuntimeError("out of\nbananas")

    monkeypatch.setattr(units, "train_unit", boom)
    job = client.post("/api/jobs", json=train_body(8)).json()
    assert drain(settings) == ["failed"]
    got = client.get(f"/api/jobs/{job['id']}").json()
    assert got["status"] == "failed" and got["error"] == "RuntimeError: out of bananas"
    assert client.get(f"/api/runs/{job['run_id']}").json()["status"] == "failed"


def test_a_job_that_never_trains_says_so_in_its_note(client, settings):
    body = {**train_body(16), "config": {"learner": {"learning_starts": 1000}}}  # 16 x 30 steps: 480 stored
    job = client.post("/api/jobs", json=body).json()
    assert drain(settings) == ["succeeded"]
    note = client.get(f"/api/jobs/{job['id']}").json()["note"]
    assert note.startswith("never trained: learner.learning_starts 1000 is more than the 480 transitions"), note
    trained = client.post("/api/jobs", json=train_body(16)).json()  # FAST: learning_starts 64
    assert drain(settings) == ["succeeded"]
    assert not (client.get(f"/api/jobs/{trained['id']}").json()["note"] or "").startswith("never trained")


def test_study_from_a_config_list(client, settings):
    body = {"kind": "study", "name": "two-teams", "evaluation": {"trials": 20}, "tags": ["s"], "configs": [
        {"preset": "fig4-nh0", "episodes": 16, "num_envs": 8, "config": FAST_CFG, "label": "homog", "seed": 0},
        {"preset": "fig4-nh0", "episodes": 16, "num_envs": 8, "config": FAST_CFG, "label": "homog", "seed": 1},
        {"preset": "fig4-nh1", "episodes": 16, "num_envs": 8, "config": FAST_CFG, "label": "het"},
        {"preset": "fig4-nh1", "episodes": 8, "num_envs": 8, "config": FAST_CFG, "label": "short"},
    ]}
    r = client.post("/api/jobs", json=body)
    assert r.status_code == 201, r.text
    job = r.json()
    assert len(job["run_ids"]) == 4 and job["run_id"] is None and job["episodes_total"] == 56
    from storage import Storage

    plan = Storage(settings.db_path).get_job(job["id"])["plan"]
    assert [len(u["runs"]) for u in plan["units"]] == [3, 1]  # stacked where the shapes agree
    assert drain(settings) == ["succeeded"]
    st = client.get(f"/api/studies/{job['id']}").json()
    assert st["status"] == "succeeded" and st["name"] == "two-teams"
    variants = {v["label"]: v for v in st["results"]["studies"]["two-teams"]["variants"]}
    assert set(variants) == {"homog", "het", "short"}
    assert variants["homog"]["seeds"] == 2 and variants["homog"]["trials"] == 40
    assert {r["label"] for r in st["results"]["runs"]} == {"homog/s0", "homog/s1", "het", "short"}
    rows = parse_csv(client.get(f"/api/studies/{job['id']}/summary.csv").text)
    assert [r["label"] for r in rows] == list(variants)
    for row in rows:
        v = variants[row["label"]]
        assert num(row["mean"]) == v["mean"] and num(row["ci95_low"]) == v["ci95"][0]
        assert num(row["failure_rate"]) == v["failure_rate"]
    listed = client.get("/api/studies").json()
    assert listed["count"] == 1 and listed["items"][0]["has_results"]
    assert client.get("/api/runs", params={"tag": "s"}).json()["count"] == 4


def test_named_study_quick_and_small(client, settings):
    r = client.post("/api/jobs", json={"kind": "study", "study": "fig4a", "quick": True, "episodes": 8, "seeds": 1,
                                       "trials": 20})
    assert r.status_code == 201, r.text
    job = r.json()
    labels = [client.get(f"/api/runs/{i}").json()["label"] for i in job["run_ids"]]
    assert labels == ["nh0/s0", "nh1/s0", "nh2/s0"]  # n_h = 3 is n_h = 0's team (all rational): trained once
    assert drain(settings) == ["succeeded"]
    st = client.get(f"/api/studies/{job['id']}").json()
    res = st["results"]
    assert st["quick"] is True and "fig4a" in res["studies"] and isinstance(res["claims"], list)
    variants = res["studies"]["fig4a"]["variants"]
    rows = parse_csv(client.get(f"/api/studies/{job['id']}/summary.csv").text)
    assert [r["label"] for r in rows] == [v["label"] for v in variants]
    assert all(r["study"] == "fig4a" for r in rows)
    assert [num(r["mean"]) for r in rows] == [v["mean"] for v in variants]
    claims = parse_csv(client.get(f"/api/studies/{job['id']}/claims.csv").text)
    assert [c["id"] for c in claims] == [c["id"] for c in res["claims"]]
    ev = client.get(f"/api/runs/{job['run_ids'][0]}/evaluation").json()
    assert ev["protocol"]["trials"] == 20


def test_study_results_before_the_job_finishes(client):
    job = client.post("/api/jobs", json={"kind": "study", "study": "fig4a", "episodes": 8, "seeds": 1,
                                         "trials": 10}).json()
    st = client.get(f"/api/studies/{job['id']}").json()
    assert st["status"] == "queued" and st["results"] is None and st["name"] == "fig4a"
    r = client.get(f"/api/studies/{job['id']}/summary.csv")
    assert r.status_code == 404 and "no results yet" in r.json()["detail"]
    other = client.post("/api/jobs", json=train_body(8)).json()
    assert client.get(f"/api/studies/{other['id']}").status_code == 404


FAST_CFG = train_body()["config"]


def test_a_run_reruns_from_its_recorded_config(client, settings):
    first = client.post("/api/jobs", json=train_body(16, seed=7)).json()
    drain(settings)
    run = client.get(f"/api/runs/{first['run_id']}").json()
    again = client.post("/api/jobs", json={"kind": "train", "config": run["config"]})
    assert again.status_code == 201, again.text
    drain(settings)
    a, b = (client.get(f"/api/runs/{r}/curve").json()["points"] for r in (first["run_id"], again.json()["run_id"]))
    assert a == b and client.get(f"/api/runs/{again.json()['run_id']}").json()["preset"] == "fig4-nh1"


def test_checkpoint_episode_never_exceeds_the_run(client, settings):
    job = client.post("/api/jobs", json=train_body(12)).json()  # 2 rounds of 8 episodes: 16 played
    drain(settings)
    run = client.get(f"/api/runs/{job['run_id']}").json()
    assert run["episodes_done"] == 12 and run["checkpoint_episode"] == 12
    assert len(client.get(f"/api/runs/{job['run_id']}/curve").json()["points"]) == 12
