"""storage job lifecycle: atomic claims, fencing, cancel, recovery, requeue."""

from __future__ import annotations

import threading

import pytest

from storage import JobLost, Storage


def run_row(label="r", episodes=10):
    return {"label": label, "preset": "p", "tags": ["t"], "config": {"episodes": episodes}, "seed": 0,
            "code_version": "v", "episodes_total": episodes}


@pytest.fixture
def st(tmp_path):
    s = Storage(tmp_path / "h.sqlite")
    yield s
    s.close()


def test_create_job_with_runs_resolves_plan_indexes(st):
    job = st.create_job("study", {"k": 1}, plan={"units": [{"runs": [1, 0]}, {"runs": [2]}]},
                        runs_new=[run_row("a"), run_row("b"), run_row("c")], episodes_total=30)
    assert job["status"] == "queued" and job["episodes_total"] == 30
    ids = job["run_ids"]
    assert len(ids) == 3
    assert job["plan"]["units"] == [{"runs": [ids[1], ids[0]]}, {"runs": [ids[2]]}]
    assert [st.get_run(i)["label"] for i in ids] == ["a", "b", "c"]
    assert all(st.get_run(i)["job_id"] == job["id"] for i in ids)


def test_claims_are_atomic_across_threads(tmp_path):
    path = tmp_path / "h.sqlite"
    s = Storage(path)
    for i in range(30):
        s.create_job("train", {"i": i})
    claimed: list[int] = []
    lock = threading.Lock()

    def worker(k):
        mine = Storage(path)
        while (job := mine.claim_job(f"w:{k}", 1000 + k)) is not None:
            with lock:
                claimed.append(job["id"])
        mine.close()

    ts = [threading.Thread(target=worker, args=(k,)) for k in range(4)]
    for t in ts:
        t.start()
    for t in ts:
        t.join()
    assert sorted(claimed) == list(range(1, 31))  # every job exactly once
    assert s.job_counts()["running"] == 30


def test_claim_takes_oldest_and_records_worker(st):
    a = st.create_job("train", {})
    st.create_job("train", {})
    job = st.claim_job("local:h:1:0", 4242)
    assert job["id"] == a["id"] and job["status"] == "running"
    assert job["pid"] == 4242 and job["worker"] == "local:h:1:0" and job["attempts"] == 1
    assert job["heartbeat"] is not None and job["started_at"] is not None


def test_progress_writes_curve_and_reports_cancel(st):
    job = st.create_job("train", {}, runs_new=[run_row()], plan={"units": [{"runs": [0]}]})
    rid = job["run_ids"][0]
    j = st.claim_job("w", 1)
    rows = [{"episode": e, "system_score": e * 1.0, "belief_reward": 0.5, "agent_belief_rewards": [0.1, 0.2],
             "epsilon": 1.0} for e in range(4)]
    assert st.record_progress(j["id"], 1, progress=0.4, episodes_done=4, curves_new={rid: rows},
                              run_episodes={rid: 4}) is False
    assert [p["episode"] for p in st.curve(rid, after=1)] == [2, 3]
    assert st.get_job(j["id"])["progress"] == 0.4
    assert st.get_run(rid)["episodes_done"] == 4
    st.request_cancel(j["id"])
    assert st.get_job(j["id"])["status"] == "running"  # the worker decides when to stop
    assert st.record_progress(j["id"], 1, progress=0.5) is True
    assert st.heartbeat(j["id"], 1) is True


def test_cancel_queued_is_immediate_and_final_jobs_are_unchanged(st):
    job = st.create_job("train", {}, runs_new=[run_row()])
    out = st.request_cancel(job["id"])
    assert out["status"] == "cancelled" and out["finished_at"] is not None
    assert st.get_run(job["run_ids"][0])["status"] == "cancelled"
    assert st.request_cancel(job["id"])["status"] == "cancelled"
    assert st.request_cancel(999) is None
    assert st.claim_job("w", 1) is None


def test_writes_of_a_stale_attempt_are_fenced(st):
    job = st.create_job("train", {})
    j = st.claim_job("w", 1)
    assert st.recover_job(j["id"], "worker died") == "requeued"
    with pytest.raises(JobLost):
        st.record_progress(j["id"], 1, progress=0.9)
    with pytest.raises(JobLost):
        st.finish_job(j["id"], 1, "succeeded")
    j2 = st.claim_job("w2", 2)
    assert j2["attempts"] == 2 and j2["id"] == job["id"]
    with pytest.raises(JobLost):
        st.heartbeat(job["id"], 1)
    st.finish_job(job["id"], 2, "succeeded")
    assert st.get_job(job["id"])["status"] == "succeeded"


def test_recovery_requeues_until_max_attempts_then_fails(st):
    job = st.create_job("train", {}, runs_new=[run_row()], max_attempts=2)
    rid = job["run_ids"][0]
    j = st.claim_job("w", 1)
    st.start_runs(j["id"], 1, {rid: 0}, {rid: "/x"})
    assert st.get_run(rid)["status"] == "running"
    assert st.recover_job(j["id"], "worker pid 1 is gone") == "requeued"
    got = st.get_job(j["id"])
    assert got["status"] == "queued" and got["pid"] is None and "requeued" in got["note"]
    assert st.get_run(rid)["status"] == "queued"
    st.claim_job("w", 1)
    assert st.recover_job(j["id"], "worker pid 1 is gone") == "failed"
    got = st.get_job(j["id"])
    assert got["status"] == "failed" and "gave up after 2 attempts" in got["error"]
    assert st.get_run(rid)["status"] == "failed"
    assert st.recover_job(j["id"], "again") is None  # not running: nothing to do


def test_recovery_of_a_cancelled_job_ends_it_cancelled(st):
    job = st.create_job("train", {})
    st.claim_job("w", 1)
    st.request_cancel(job["id"])
    assert st.recover_job(job["id"], "worker killed") == "cancelled"
    assert st.get_job(job["id"])["status"] == "cancelled"


def test_shutdown_requeue_does_not_use_up_an_attempt(st):
    job = st.create_job("train", {}, max_attempts=1)
    for _ in range(3):
        j = st.claim_job("w", 1)
        assert j["attempts"] == 1
        st.requeue_job(job["id"], 1, "server shutdown")
    assert st.get_job(job["id"])["status"] == "queued"


def test_finish_job_sets_unfinished_runs(st):
    job = st.create_job("study", {}, runs_new=[run_row("a"), run_row("b")])
    a, b = job["run_ids"]
    st.claim_job("w", 1)
    st.finish_runs(job["id"], 1, {a: {"score_last20": 1.0}})
    st.finish_job(job["id"], 1, "cancelled")
    assert st.get_run(a)["status"] == "succeeded" and st.get_run(a)["summary"] == {"score_last20": 1.0}
    assert st.get_run(b)["status"] == "cancelled"
    with pytest.raises(ValueError):
        st.finish_job(job["id"], 1, "running")


def test_list_jobs_filters(st):
    for k in ("train", "evaluate", "train"):
        st.create_job(k, {})
    st.claim_job("w", 1)
    items, total = st.list_jobs(status=["queued"])
    assert total == 2 and all(j["status"] == "queued" for j in items)
    items, _ = st.list_jobs(kind="train")
    assert [j["id"] for j in items] == [3, 1]
    items, _ = st.list_jobs(after_id=1, ascending=True)
    assert [j["id"] for j in items] == [2, 3]


def test_set_note_is_fenced_by_attempt(st):
    job = st.create_job("train", {})
    held = st.claim_job("w", 1)
    st.set_note(job["id"], held["attempts"], "running as 2 ray tasks")
    assert st.get_job(job["id"])["note"] == "running as 2 ray tasks"
    with pytest.raises(JobLost):
        st.set_note(job["id"], held["attempts"] + 1, "from a stale attempt")
    assert st.get_job(job["id"])["note"] == "running as 2 ray tasks"


def test_check_writable(st, tmp_path):
    st.check_writable()  # a writable file: no error, nothing changes
    from storage import SCHEMA_VERSION

    assert st.schema_version() == SCHEMA_VERSION


def test_the_status_and_kind_enums_are_the_schema_checks(tmp_path):
    """The migrated schema's CHECK constraints list exactly the enums' values (a new status needs a migration)."""
    import re

    from storage import KINDS, PIECE_STATUSES, STATUSES, JobKind, JobStatus, PieceStatus

    s = Storage(tmp_path / "h.sqlite")
    with s.db.read() as c:
        tables = dict(c.execute("SELECT name, sql FROM sqlite_schema WHERE type = 'table'").fetchall())
    s.close()
    expected = {"jobs": {"status": STATUSES, "kind": KINDS}, "runs": {"status": STATUSES},
                "pieces": {"status": PIECE_STATUSES}}
    for table, columns in expected.items():
        checks = dict(re.findall(r"CHECK \((kind|status) IN \(([^)]*)\)\)", tables[table]))
        assert set(checks) == set(columns), table
        for col, values in checks.items():
            assert tuple(v.strip().strip("'") for v in values.split(",")) == columns[col], (table, col)
    assert tuple(JobStatus) == STATUSES and tuple(JobKind) == KINDS and tuple(PieceStatus) == PIECE_STATUSES
