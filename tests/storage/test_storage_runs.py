"""storage runs, curves, evaluations, studies: filters, sorting, cascade deletes."""

from __future__ import annotations

import pytest

from storage import RunBusy, Storage


def run_row(label, preset="p", tags=(), seed=0):
    return {"label": label, "preset": preset, "tags": list(tags), "config": {"seed": seed}, "seed": seed,
            "code_version": "v", "episodes_total": 10}


def points(n, start=0):
    return [{"episode": e, "system_score": float(e), "belief_reward": 0.5, "agent_belief_rewards": [0.1],
             "epsilon": 0.5} for e in range(start, start + n)]


@pytest.fixture
def st(tmp_path):
    s = Storage(tmp_path / "h.sqlite")
    yield s
    s.close()


def _finished_job(st, rows):
    job = st.create_job("train", {}, runs_new=rows)
    st.claim_job("w", 1)
    return job


def test_filters_sort_and_paging(st):
    job = _finished_job(st, [run_row("a", "fig4-nh0", ["x"]), run_row("b", "fig4-nh1", ["x", "y"]),
                             run_row("c", "fig4-nh1", ["y"])])
    a, b, c = job["run_ids"]
    st.finish_runs(job["id"], 1, {a: {"mean_score": 3.0}, b: {"mean_score": 5.0}})
    st.finish_job(job["id"], 1, "succeeded")
    assert st.list_runs(preset="fig4-nh1")[1] == 2
    assert [r["label"] for r in st.list_runs(tag="x", sort="id")[0]] == ["a", "b"]
    assert [r["id"] for r in st.list_runs(sort="-score")[0]] == [b, a, c]  # no score sorts last
    assert [r["id"] for r in st.list_runs(sort="score")[0]] == [a, b, c]
    items, total = st.list_runs(sort="id", limit=1, offset=1)
    assert total == 3 and [r["id"] for r in items] == [b]
    assert st.list_runs(status=["succeeded"])[1] == 3


def test_curve_upsert_truncate_after(st):
    job = _finished_job(st, [run_row("a")])
    rid = job["run_ids"][0]
    st.record_progress(job["id"], 1, curves_new={rid: points(8)})
    st.record_progress(job["id"], 1, curves_new={rid: points(2, 6)})  # rewritten after a resume: no duplicates
    assert [p["episode"] for p in st.curve(rid)] == list(range(8))
    st.start_runs(job["id"], 1, {rid: 5}, {rid: "/d"})  # resume from a checkpoint at episode 5
    assert [p["episode"] for p in st.curve(rid)] == list(range(5))
    assert [p["episode"] for p in st.curve(rid, after=2)] == [3, 4]
    assert st.curve(rid, after=2, limit=1)[0]["agent_belief_rewards"] == [0.1]


def test_evaluation_round_trip_and_latest(st):
    job = _finished_job(st, [run_row("a")])
    rid = job["run_ids"][0]
    trials = {"team": [{"trial": i, "score": i / 2, "completion_step": None if i % 2 else i, "failed": bool(i % 2),
                        "completion_score": i / 4} for i in range(4)],
              "random": [{"trial": 0, "score": 0.0, "completion_step": 3, "failed": False}]}
    e1 = st.save_evaluation(job["id"], 1, rid, protocol={"trials": 4}, summary={"team": {"mean": 1.0},
                            "baselines": {}}, trials=trials, code_version="v", run_summary={"mean_score": 1.0})
    e2 = st.save_evaluation(job["id"], 1, rid, protocol={"trials": 4}, summary={"team": {"mean": float("nan")},
                            "baselines": {}}, trials=trials, code_version="v")
    ev = st.evaluation(rid)
    assert ev["id"] == e2 and ev["summary"]["team"]["mean"] is None  # NaN stored as null
    ev1 = st.evaluation(rid, e1)
    assert ev1["trials"]["team"] == trials["team"]
    assert ev1["trials"]["random"] == [{**trials["random"][0], "completion_score": None}]  # not given: null
    assert st.evaluation(rid + 1, e1) is None
    assert st.get_run(rid)["summary"] == {"mean_score": 1.0, "eval_id": e1}
    assert [e["id"] for e in st.evaluations_for_job(job["id"])] == [e1, e2]


def test_delete_cascades_and_refuses_busy_runs(st):
    job = _finished_job(st, [run_row("a")])
    rid = job["run_ids"][0]
    st.record_progress(job["id"], 1, curves_new={rid: points(3)})
    st.save_evaluation(job["id"], 1, rid, protocol={}, summary={"team": {}, "baselines": {}},
                       trials={"team": [{"trial": 0, "score": 1.0, "completion_step": 1, "failed": False}]},
                       code_version="v")
    with pytest.raises(RunBusy, match="in use by job"):
        st.delete_run(rid)
    st.finish_job(job["id"], 1, "succeeded")
    assert st.delete_run(rid) is True
    assert st.get_run(rid) is None and st.curve(rid) == [] and st.evaluation(rid) is None
    with st.db.read() as c:
        assert c.execute("SELECT COUNT(*) FROM evaluations").fetchone()[0] == 0
    assert st.delete_run(rid) is False
    assert st.integrity_check() == "ok"


def test_studies_listed_with_their_jobs(st):
    job = st.create_job("study", {"study": "fig4a", "quick": True})
    st.create_job("study", {"configs": [], "name": "mine"})
    st.claim_job("w", 1)
    st.save_study(job["id"], 1, "fig4a", True, {"studies": {}, "claims": [], "x": float("inf")})
    items, total = st.list_studies()
    assert total == 2
    by = {s["job_id"]: s for s in items}
    assert by[job["id"]]["has_results"] and by[job["id"]]["name"] == "fig4a" and by[job["id"]]["quick"]
    assert by[job["id"] + 1]["name"] == "mine" and not by[job["id"] + 1]["has_results"]
    assert st.get_study(job["id"])["results"]["x"] is None
