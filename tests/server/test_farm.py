"""A study, sweep or search job's pieces on every idle local worker (issue 23, server/executors/farm.py):
two real worker processes give the numbers of one process, value for value; a piece's worker SIGKILLed
mid-piece is requeued alone and the job ends equal; a cancel stops every piece; the job's progress counts
every piece; and the claim shares the workers out between jobs (storage, no processes)."""

from __future__ import annotations

import json
import os
import signal

import pytest
from server_helpers import LocalApp, differences, drain, local_outcome, outcome, study_body, train_body, wait_for

from storage import Storage

pytestmark = pytest.mark.slow
# The writer a test holds one worker with, so the other is the one that claims the study (and both are
# ready: each has claimed something), then lets go of by cancelling it.
BLOCKER = {**train_body(100_000, label="blocker"),
           "config": {"learner": {"learning_starts": 1_000_000, "buffer_size": 2000, "hidden": [16]}}}


def _on_both_workers(app: LocalApp, body: dict) -> tuple[dict, dict]:
    """Submit `body` so that it is coordinated by one worker while the other is free to take its pieces:
    the blocker holds a worker, the study goes to the other, then the blocker is cancelled."""
    blocker = app.submit(BLOCKER)
    wait_for(lambda: app.job(blocker["id"])["status"] == "running", 120, 0.1, "the blocker to run")
    job = app.submit(body)
    wait_for(lambda: app.storage.job_pieces(job["id"]), 120, 0.1, "the study's pieces to be planned")
    assert app.client.post(f"/api/jobs/{blocker['id']}/cancel").status_code == 200
    return job, app.job(job["id"])


def test_a_study_on_two_workers_gives_the_numbers_of_one_process(tmp_path, client, settings):
    body = study_body(episodes=64, checkpoint_every=16)  # 4 runs of one stack: 2 pieces of 2 on 2 workers
    with LocalApp(tmp_path, workers=2) as app:
        job, _ = _on_both_workers(app, body)
        seen = []  # the job's episodes as the dashboard polls them
        done = wait_for(lambda: (j := app.job(job["id"]), seen.append(j["episodes_done"]))[0]["status"]
                        not in ("queued", "running") and j, 240, 0.05, "the study")
        assert done["status"] == "succeeded", done["error"]
        pieces = app.storage.job_pieces(job["id"])
        assert [len(p["spec"]["units"][0]["runs"]) for p in pieces] == [2, 2]
        assert len({p["worker"] for p in pieces}) == 2, pieces  # each worker ran one
        assert {p["status"] for p in pieces} == {"done"} and all(p["tries"] == 0 for p in pieces)
        assert done["result"]["local"]["pieces"] == 2 and done["result"]["local"]["workers"] == 2
        assert done["note"] == "split into 2 pieces for up to 2 local workers"
        got = outcome(app.client, done)
    # the job's count adds every piece's up, and only moves forward
    assert seen == sorted(seen) and seen[-1] == done["episodes_total"] == 4 * 64
    assert sum(p["done"] for p in pieces) == 4 * 64
    ref = local_outcome(client, settings, body)  # one process: the 4 runs stacked in one Trainer
    assert got == ref, differences(got, ref)[:5]


def test_a_sigkilled_piece_worker_is_requeued_alone_and_the_job_ends_equal(tmp_path, client, settings):
    body = study_body(episodes=160, checkpoint_every=16)
    with LocalApp(tmp_path, workers=2) as app:
        job, running = _on_both_workers(app, body)
        coordinator = running["pid"]

        def helper_checkpointed():
            for p in app.storage.running_pieces():
                if p["job_id"] == job["id"] and p["pid"] != coordinator:
                    runs = [app.storage.get_run(r) for r in p["spec"]["units"][0]["runs"]]
                    if all((r["checkpoint_episode"] or 0) >= 16 for r in runs):
                        return p
            return None

        victim = wait_for(helper_checkpointed, 240, 0.05, "the other worker's piece to checkpoint")
        os.kill(victim["pid"], signal.SIGKILL)
        done = app.wait(job["id"])
        assert done["status"] == "succeeded", done["error"]
        assert done["attempts"] == 1 and done["pid"] is None  # the job itself was never requeued
        pieces = {p["id"]: p for p in app.storage.job_pieces(job["id"])}
        assert pieces[victim["id"]]["tries"] == 1 and "exited with code -9" in pieces[victim["id"]]["note"]
        assert [p["tries"] for i, p in pieces.items() if i != victim["id"]] == [0]  # only that piece
        assert {p["status"] for p in pieces.values()} == {"done"}
        got = outcome(app.client, done)
    ref = local_outcome(client, settings, body)
    assert got == ref, differences(got, ref)[:5]


def test_cancelling_a_split_job_stops_every_piece(tmp_path):
    body = study_body(episodes=100_000, checkpoint_every=400)
    with LocalApp(tmp_path, workers=2) as app:
        job, _ = _on_both_workers(app, body)
        wait_for(lambda: len([p for p in app.storage.running_pieces() if p["job_id"] == job["id"]]) == 2, 240,
                 0.05, "both pieces to run")
        assert app.client.post(f"/api/jobs/{job['id']}/cancel").status_code == 200
        done = app.wait(job["id"], 120)
        assert done["status"] == "cancelled"
        wait_for(lambda: not app.storage.running_pieces(), 120, 0.1, "every piece to stop")
        assert {p["status"] for p in app.storage.job_pieces(job["id"])} == {"cancelled"}
        runs = [app.storage.get_run(r) for r in done["run_ids"]]
        assert {r["status"] for r in runs} == {"cancelled"} and all(r["episodes_done"] < 100_000 for r in runs)
        nxt = app.submit(train_body(16))  # both workers are free again
        assert app.wait(nxt["id"])["status"] == "succeeded"


def test_a_failing_piece_fails_the_job_with_its_own_error(tmp_path):
    """Both workers busy, a study queued whose evaluation fails at run time (its plan tampered with): once
    they are free, its pieces fail on both, and the job fails with the pieces' one-line error."""
    with LocalApp(tmp_path, workers=2) as app:
        blockers = [app.submit({**BLOCKER, "seed": s}) for s in (0, 1)]
        wait_for(lambda: all(app.job(b["id"])["status"] == "running" for b in blockers), 120, 0.1, "the blockers")
        job = app.submit(study_body(episodes=16))
        with app.storage.db.write() as c:  # evaluated on -5 trials: a SpecError once trained, in the worker
            plan = json.loads(c.execute("SELECT plan FROM jobs WHERE id = ?", (job["id"],)).fetchone()[0])
            for u in plan["units"]:
                u["eval"]["trials"] = -5
            c.execute("UPDATE jobs SET plan = ? WHERE id = ?", (json.dumps(plan), job["id"]))
        for b in blockers:
            app.client.post(f"/api/jobs/{b['id']}/cancel")
        done = app.wait(job["id"])
        assert done["status"] == "failed" and done["error"].startswith("SpecError: evaluation.trials"), done
        wait_for(lambda: not app.storage.running_pieces(), 120, 0.1, "every piece to end")
        assert {p["status"] for p in app.storage.job_pieces(job["id"])} <= {"failed", "cancelled"}
        nxt = app.submit(train_body(16))
        assert app.wait(nxt["id"])["status"] == "succeeded"


# ---------------------------------------------------------------------------------------------- the claim
def _running_job(st: Storage, worker: str, pieces: int) -> dict:
    st.create_job("study", {})
    job = st.claim_work(worker, 1)
    assert job is not None and job[0] == "job"
    st.plan_pieces(job[1]["id"], job[1]["attempts"], 0, [{"units": [{"runs": [i]}]} for i in range(pieces)])
    return job[1]


def test_an_idle_worker_takes_a_queued_job_first_then_the_least_staffed_job(tmp_path):
    st = Storage(tmp_path / "h.sqlite")
    a = _running_job(st, "w1", 4)  # w1 coordinates a
    got = st.claim_work("w2", 2)
    assert got[0] == "piece" and got[2]["id"] == a["id"] and got[1]["idx"] == 0 and got[1]["worker"] == "w2"
    b = st.create_job("study", {})
    assert st.claim_work("w3", 3)[1]["id"] == b["id"]  # a queued job before any piece
    st.plan_pieces(b["id"], 1, 0, [{"units": [{"runs": [9]}]}, {"units": [{"runs": [10]}]}])
    # a: w1 and w2 on it; b: w3 only -> b's piece
    assert st.claim_work("w4", 4)[2]["id"] == b["id"]
    # a: 2 workers, b: 2 workers -> the older, a
    assert st.claim_work("w5", 5)[2]["id"] == a["id"]
    st.request_cancel(a["id"])  # a job being cancelled gives out no more pieces
    assert st.claim_work("w6", 6)[2]["id"] == b["id"]
    assert st.claim_work("w7", 7) is None
    st.close()


def test_a_piece_stops_writing_once_it_is_not_its_workers(tmp_path):
    st = Storage(tmp_path / "h.sqlite")
    a = _running_job(st, "w1", 2)
    _, p, _ = st.claim_work("w2", 2)
    assert st.piece_heartbeat(p["id"], "w2") is None and st.record_piece(p["id"], "w2", done=8) is False
    assert st.recover_pieces("worker w2 died", worker="w2") == [(p["id"], "requeued")]
    assert st.piece_heartbeat(p["id"], "w2") == "gone"
    with pytest.raises(Exception, match="no longer held"):
        st.record_piece(p["id"], "w2", done=16)
    _, p2, _ = st.claim_work("w3", 3)
    assert p2["id"] == p["id"] and p2["tries"] == 1
    st.finish_job(a["id"], 1, "failed", error="x")  # the coordinator ends the job: its pieces are told to stop
    assert st.piece_heartbeat(p["id"], "w3") == "gone"
    with pytest.raises(Exception, match="told to stop"):
        st.record_piece(p["id"], "w3", done=16)
    st.finish_piece(p["id"], "w3", "cancelled")  # its own end needs only that it still holds it
    assert [q["status"] for q in st.job_pieces(a["id"])] == ["cancelled", "cancelled"]  # the queued one too
    b = _running_job(st, "w1", 2)
    _, q, _ = st.claim_work("w4", 4)
    st.request_cancel(b["id"])
    assert st.piece_heartbeat(q["id"], "w4") == "cancel" and st.record_piece(q["id"], "w4", done=1) is True
    st.close()


def test_a_shutdown_keeps_the_pieces_done_and_a_new_attempt_plans_its_own(tmp_path):
    st = Storage(tmp_path / "h.sqlite")
    a = _running_job(st, "w1", 3)
    specs = [q["spec"] for q in st.batch_pieces(a["id"], 1, 0)]
    p0 = st.claim_piece(a["id"], 1, "w1", 1)
    st.finish_piece(p0["id"], "w1", "done", result={"x": 1})
    _, p1, _ = st.claim_work("w2", 2)
    st.requeue_job(a["id"], 1, "server stopped", count_attempt=False)  # a shutdown: the attempt number stays
    job = st.claim_work("w1", 1)[1]
    assert job["attempts"] == 1
    again = st.plan_pieces(a["id"], 1, 0, specs)
    assert [(q["id"], q["status"]) for q in again] == [(p0["id"], "done"), (p1["id"], "queued"),
                                                       (again[2]["id"], "queued")]
    assert again[0]["result"] == {"x": 1}
    assert st.recover_job(a["id"], "worker w1 died") == "requeued"  # a crash: a new attempt number
    job = st.claim_work("w1", 1)[1]
    assert job["attempts"] == 2
    fresh = st.plan_pieces(a["id"], 2, 0, specs)
    assert {q["status"] for q in fresh} == {"queued"} and not {q["id"] for q in fresh} & {p0["id"], p1["id"]}
    assert st.job_pieces(a["id"]) == fresh  # the first attempt's are gone
    st.close()


def test_a_search_on_two_workers_gives_the_numbers_of_one_process(tmp_path, client, settings):
    """Stage one's potentials and every rung's runs as pieces on both workers: the summary of one process."""
    from test_api_search import SMALL
    from test_ray_search import _comparable

    with LocalApp(tmp_path, workers=2) as app:
        job, _ = _on_both_workers(app, SMALL)
        done = app.wait(job["id"])
        assert done["status"] == "succeeded", done["error"]
        pieces = app.storage.job_pieces(job["id"])
        assert {p["batch"] for p in pieces} == {0, 1, 2}  # stage one, then each of the two rungs
        assert all("potentials" in p["spec"] for p in pieces if p["batch"] == 0) and len(pieces) > 3
        got = app.client.get(f"/api/searches/{job['id']}").json()["results"]
    ref_job = client.post("/api/jobs", json=SMALL).json()
    assert drain(settings) == ["succeeded"]
    ref = client.get(f"/api/searches/{ref_job['id']}").json()["results"]
    a, b = _comparable(got), _comparable(ref)
    assert a == b, differences(a, b)[:5]
