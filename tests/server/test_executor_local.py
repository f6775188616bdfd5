"""The local executor's supervisor, with stand-in worker processes: recovery on start-up, a dead worker's
job requeued and the worker respawned, a cancel the worker ignores escalated to SIGTERM then SIGKILL; the
executor registry; the job-outcome state machine every executor ends its jobs with."""

from __future__ import annotations

import subprocess
import sys
import time

import pytest
from server_helpers import pid_alive, wait_for

from server.executors import create_executor
from server.executors.base import Executor
from server.executors.local import LocalExecutor
from server.settings import Settings
from storage import Storage

STUBBORN = "import signal, time; signal.signal(signal.SIGTERM, signal.SIG_IGN); time.sleep(120)"


@pytest.fixture
def ex(tmp_path):
    settings = Settings(db_path=tmp_path / "h.sqlite", cancel_grace=0.3, kill_grace=0.3, stale_after=5)
    st = Storage(settings.db_path)
    e = LocalExecutor(st, settings, workers=1)
    e._spawn = lambda slot: _stub(slot, "import time; time.sleep(120)")  # no real workers
    yield e
    for s in e.slots:
        if s.proc and s.proc.poll() is None:
            s.proc.kill()
            s.proc.wait()
    st.close()


def _stub(slot, code):
    slot.proc = subprocess.Popen([sys.executable, "-c", code])
    slot.started = time.monotonic()
    slot.term_sent.clear()


def _hold(ex, job, slot=None):
    """Make `job` look claimed by a worker: the slot's process, or a pid that no longer exists."""
    slot = slot or ex.slots[0]
    j = ex.storage.claim_job(slot.worker_id, slot.proc.pid if slot.proc else 999_999)
    assert j["id"] == job["id"]
    return j


def test_start_up_recovers_jobs_whose_worker_is_gone(ex):
    job = ex.storage.create_job("train", {})
    j = ex.storage.claim_job(f"local:{ex.host}:1:0", 999_999)  # an earlier server's worker, long dead
    assert j["status"] == "running" and not pid_alive(999_999)
    assert ex.recover_orphans() == [(job["id"], "requeued")]
    assert "worker pid 999999 is gone" in ex.storage.get_job(job["id"])["note"]
    other = ex.storage.claim_job("ray:elsewhere:1:0", 999_999)  # another host: only a stale heartbeat counts
    assert ex.recover_orphans() == []
    with ex.storage.db.write() as c:
        c.execute("UPDATE jobs SET heartbeat = heartbeat - 60 WHERE id = ?", (other["id"],))
    assert ex.recover_orphans() == [(other["id"], "requeued")]
    assert "stopped sending heartbeats" in ex.storage.get_job(other["id"])["note"]


def test_a_dead_worker_is_respawned_and_its_job_requeued(ex):
    slot = ex.slots[0]
    _stub(slot, "import time; time.sleep(120)")
    job = ex.storage.create_job("train", {})
    _hold(ex, job, slot)
    first = slot.proc.pid
    slot.proc.kill()
    slot.proc.wait()
    ex._check_workers()
    got = ex.storage.get_job(job["id"])
    assert got["status"] == "queued" and "exited with code" in got["note"]
    # respawned, after a short backoff since it died young
    wait_for(lambda: (ex._check_workers(), slot.proc is not None)[1], 30, 0.1, "the respawn")
    assert slot.proc.pid != first and slot.proc.poll() is None


def test_an_ignored_cancel_is_escalated_to_sigterm_then_sigkill(ex):
    slot = ex.slots[0]
    _stub(slot, STUBBORN)
    job = ex.storage.create_job("train", {})
    _hold(ex, job, slot)
    ex.storage.request_cancel(job["id"])
    pid = slot.proc.pid
    wait_for(lambda: (ex._scan_jobs(), slot.proc.poll() is not None)[1], 30, 0.1, "the stubborn worker to die")
    assert slot.term_sent  # SIGTERM first (ignored), then SIGKILL
    ex._check_workers()
    assert ex.storage.get_job(job["id"])["status"] == "cancelled"
    assert not pid_alive(pid)


def test_stop_requeues_held_jobs_without_using_an_attempt(ex):
    ex.start()
    slot = ex.slots[0]
    wait_for(lambda: slot.proc is not None, 10, 0.05, "the stub worker")
    job = ex.storage.create_job("train", {})
    _hold(ex, job, slot)
    ex.stop()
    got = ex.storage.get_job(job["id"])
    assert got["status"] == "queued" and got["attempts"] == 0 and "server stopped" in got["note"]
    assert slot.proc is None


def test_create_executor(tmp_path):
    st = Storage(tmp_path / "h.sqlite")
    s = Settings(db_path=tmp_path / "h.sqlite")
    assert isinstance(create_executor("local", st, s), Executor)
    with pytest.raises(ValueError, match="must be one of local, ray"):
        create_executor("slurm", st, s)


def test_executors_come_from_the_registry_and_base_imports_none_of_them():
    import subprocess as sp

    code = ("import sys, server.executors as ex; import server.executors.base;"
            "print(sorted(ex.EXECUTORS), [m for m in ('server.executors.local', 'server.executors.ray') "
            "if m in sys.modules])")
    out = sp.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.strip()
    assert out == "['local', 'ray'] []"  # nothing imported until asked for


@pytest.mark.parametrize("raised, outcome, status", [
    (None, "succeeded", "succeeded"),
    ("cancelled", "cancelled", "cancelled"),
    ("interrupted", "requeued", "queued"),
    ("storage", "requeued", "queued"),
    ("storage-last", "failed", "failed"),
    ("bug", "failed", "failed"),
    ("lost", "lost", "running"),
])
def test_the_job_outcome_state_machine(tmp_path, raised, outcome, status):
    """server/executors/outcome.py, which the local worker and the Ray driver both end their jobs with."""
    import sqlite3

    from server.executors.outcome import Backoff, run_job
    from server.jobs import Cancelled, Interrupted
    from storage import JobLost

    st = Storage(tmp_path / "h.sqlite")
    try:
        st.create_job("train", {}, max_attempts=1 if raised == "storage-last" else 3)
        job = st.claim_job("w", 1)

        def body():
            errors = {"cancelled": Cancelled("x"), "interrupted": Interrupted("x"), "bug": ValueError("out of\nmilk"),
                      "storage": sqlite3.OperationalError("database or disk is full"),
                      "storage-last": sqlite3.OperationalError("database or disk is full"), "lost": JobLost("x")}
            if raised:
                raise errors[raised]
            return {"answer": 42}

        retry = Backoff(0.01, lambda: False, "w")
        assert run_job(st, job, body, retry, interrupted_note="stopped; resumes", max_attempts=3) == outcome
        got = st.get_job(job["id"])
        assert got["status"] == status
        assert retry.failed == (raised in ("storage", "storage-last"))  # the caller then backs off
        if raised is None:
            assert got["result"]["answer"] == 42
        if raised == "interrupted":
            assert got["attempts"] == 0 and got["note"] == "stopped; resumes"  # no attempt used
        if raised == "storage":
            assert got["attempts"] == 1 and "storage unavailable: database or disk is full; requeued" in got["note"]
        if raised == "storage-last":
            assert got["error"] == "storage unavailable: database or disk is full; gave up after 1 attempts"
        if raised == "bug":
            assert got["error"] == "ValueError: out of milk"
    finally:
        st.close()
