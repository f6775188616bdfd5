"""Faults: a worker SIGKILLed mid-training, a full or read-only database, a server started on a database it
cannot write. (The server SIGKILLed mid-job and restarted: tests/server/test_serve_restart.py.)"""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import threading
import time

import pytest
from rel_helpers import NO_UPDATES, disk_full, read_only
from server_helpers import Serve, TestClient, pid_alive, train_body, wait_for

from server.api.app import create_app
from server.executors.local import LocalExecutor
from server.executors.worker import Worker
from storage import Storage

EPISODES = 400


def _job(c, jid):
    return c.get(f"/api/jobs/{jid}").json()


@pytest.mark.slow
def test_worker_sigkilled_mid_training_is_requeued_and_resumes_from_its_last_checkpoint(tmp_path):
    with Serve(tmp_path, workers=1, checkpoint_every=16) as s:
        c = s.client
        job = c.post("/api/jobs", json={**train_body(EPISODES, label="killed"), "config": NO_UPDATES}).json()
        rid = job["run_id"]
        wait_for(lambda: (c.get(f"/api/runs/{rid}").json()["checkpoint_episode"] or 0) >= 32,
                 what="two checkpoints")
        first = _job(c, job["id"])
        assert first["status"] == "running" and first["pid"] in s.worker_pids
        os.kill(first["pid"], signal.SIGKILL)
        wait_for(lambda: not pid_alive(first["pid"]), 30, what="the worker to die")
        at_kill = c.get(f"/api/runs/{rid}").json()["checkpoint_episode"]  # the dead worker writes no more
        assert at_kill >= 32

        # Watch it come back: the job is requeued and a new worker resumes it at the checkpoint, so neither
        # the job's episodes nor the run's checkpoint ever go below that checkpoint (a fresh start resets both;
        # the episodes the dead worker played after its last checkpoint are played again).
        seen = []
        while (j := _job(c, job["id"]))["status"] in ("queued", "running"):
            run = c.get(f"/api/runs/{rid}").json()
            seen.append((j["status"], j["attempts"], j["episodes_done"], run["checkpoint_episode"]))
            assert run["checkpoint_episode"] is not None and run["checkpoint_episode"] >= at_kill, seen[-3:]
            assert len(seen) < 2000, "the job did not finish"
            time.sleep(0.1)
        assert j["status"] == "succeeded", j
        assert j["attempts"] == 2 and "exited with code -9" in j["note"] and "requeued" in j["note"]
        assert "resumes from its last checkpoint" in j["note"]
        done = [e for _, _, e, _ in seen]
        assert min(done) >= at_kill, f"episodes went below the checkpoint {at_kill}: restarted, not resumed"
        assert any(a == 2 and st == "running" for st, a, _, _ in seen)  # we saw the second attempt run
        points = c.get(f"/api/runs/{rid}/curve").json()["points"]
        assert [p["episode"] for p in points] == list(range(EPISODES))  # no gap, no duplicate
        assert c.get("/api/health").json()["executor"]["workers"][0]["pid"] != first["pid"]  # respawned


@pytest.mark.slow
def test_worker_killed_on_its_last_attempt_fails_the_job_with_the_reason(tmp_path, settings):
    import dataclasses

    settings = dataclasses.replace(settings, max_attempts=1, poll_interval=0.1)
    st = Storage(settings.db_path)
    ex = LocalExecutor(st, settings, workers=1)
    try:
        with TestClient(create_app(storage=st, settings=settings, executor=ex)) as c:
            job = c.post("/api/jobs", json={**train_body(EPISODES), "config": NO_UPDATES}).json()
            j = wait_for(lambda: (j := _job(c, job["id"]))["episodes_done"] > 0 and j, what="the job to train")
            os.kill(j["pid"], signal.SIGKILL)
            j = wait_for(lambda: (j := _job(c, job["id"]))["status"] == "failed" and j, 30, what="the job to fail")
            assert "exited with code -9" in j["error"] and "gave up after 1 attempts" in j["error"]
            assert j["pid"] is None or not pid_alive(j["pid"])
            run = c.get(f"/api/runs/{job['run_id']}").json()
            assert run["status"] == "failed" and run["error"] == j["error"]
            # and the respawned worker takes the next job as usual
            nxt = c.post("/api/jobs", json=train_body(16)).json()
            assert wait_for(lambda: _job(c, nxt["id"])["status"] == "succeeded", what="the next job")
    finally:
        st.close()


def test_a_full_database_gives_503_json_and_recovers_without_a_restart(make_client, storage, monkeypatch):
    client = make_client(max_queued=10**6)
    full = disk_full(monkeypatch, storage)  # the file cannot grow: submissions fill what room is left
    statuses = []
    while (r := client.post("/api/jobs", json=train_body(16, label="x" * 60))).status_code == 201:
        statuses.append(r.status_code)
        assert len(statuses) < 500, "the database never filled up"
    assert r.status_code == 503, r.text
    assert r.json() == {"detail": "storage unavailable: database or disk is full", "field": None}
    assert r.headers["retry-after"].isdigit()
    assert client.get("/api/health").status_code == 200  # reads go on
    assert client.get("/api/jobs").json()["count"] == len(statuses)  # nothing half-written landed
    full.lift()
    assert client.post("/api/jobs", json=train_body(16)).status_code == 201
    assert storage.integrity_check() == "ok"


def test_a_read_only_database_gives_503_json(client, storage, monkeypatch):
    job = client.post("/api/jobs", json=train_body(16)).json()
    done = client.post("/api/jobs", json=train_body(16)).json()
    assert client.post(f"/api/jobs/{done['id']}/cancel").json()["status"] == "cancelled"  # its run is free
    read_only(monkeypatch)
    # a free run and one a queued job uses alike: the delete's write transaction is refused first
    for method, path, body in [("POST", "/api/jobs", train_body(16)), ("POST", f"/api/jobs/{job['id']}/cancel", None),
                               ("DELETE", f"/api/runs/{done['run_id']}", None),
                               ("DELETE", f"/api/runs/{job['run_id']}", None)]:
        r = client.request(method, path, json=body)
        assert r.status_code == 503, (path, r.text)
        assert "readonly database" in r.json()["detail"] and r.json()["field"] is None
    assert client.get(f"/api/jobs/{job['id']}").json()["status"] == "queued"
    assert client.get(f"/api/runs/{done['run_id']}").status_code == 200  # nothing was deleted


def test_a_worker_on_a_full_disk_requeues_backs_off_then_fails_with_the_reason(client, storage, settings, monkeypatch):
    import dataclasses

    settings = dataclasses.replace(settings, poll_interval=0.01, max_attempts=3)
    job = client.post("/api/jobs", json={**train_body(400), "config": NO_UPDATES}).json()
    full = disk_full(monkeypatch, storage)
    w = Worker(settings, "test:host:1:0", None)
    waits: list[float] = []
    real_sleep = w._sleep
    monkeypatch.setattr(w, "_sleep", lambda s: (waits.append(s), real_sleep(s)))
    outcome = {}

    def watch():
        try:
            j = wait_for(lambda: (j := storage.get_job(job["id"]))["status"] == "failed" and j, 60,
                         what="the job to fail")
            outcome["failed"] = j
            full.lift()  # room again: the same worker, never restarted, runs the next job
            nxt = client.post("/api/jobs", json=train_body(16)).json()
            outcome["next"] = wait_for(lambda: (j := storage.get_job(nxt["id"]))["status"] == "succeeded" and j, 60,
                                       what="the next job")
        finally:
            w.stopper.request("shutdown")

    handlers = {s: signal.getsignal(s) for s in (signal.SIGTERM, signal.SIGINT, signal.SIGUSR1)}
    t = threading.Thread(target=watch)
    t.start()
    try:
        assert w.serve() == 0  # returns only on shutdown: no crash on the way
    finally:
        t.join()
        for s, h in handlers.items():
            signal.signal(s, h)
        w.storage.close()
    j = outcome["failed"]
    assert j["attempts"] == 3
    assert j["error"] == "storage unavailable: database or disk is full; gave up after 3 attempts"
    assert storage.get_run(job["run_id"])["status"] == "failed"
    assert waits[:3] == [w.backoff(1), w.backoff(2), w.backoff(3)] and w.backoff(1) < w.backoff(2) < w.backoff(3)
    assert "next" in outcome
    assert storage.integrity_check() == "ok"


def _chattr(flag: str, *paths) -> bool:
    return shutil.which("chattr") is not None and subprocess.run(
        ["chattr", flag, *map(str, paths)], capture_output=True).returncode == 0


def test_serve_on_an_unwritable_database_exits_with_a_one_line_message(tmp_path):
    """Tests run as root, so chmod would not stop a write: use what stops root too (a read-only filesystem,
    a directory, an immutable file)."""
    locked = tmp_path / "immutable.sqlite"
    Storage(locked).close()
    cases = {"read-only filesystem": "/proc/htlab.sqlite", "a directory": str(tmp_path)}
    immutable = _chattr("+i", locked)
    if immutable:
        cases["an immutable file"] = str(locked)
    try:
        procs = {name: subprocess.Popen([sys.executable, "-m", "server.cli", "serve", "--db", db, "--port", "1"],
                                        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=tmp_path)
                 for name, db in cases.items()}
        errs = {}
        for name, p in procs.items():
            out, errs[name] = p.communicate(timeout=120)
            lines = errs[name].strip().splitlines()
            assert p.returncode == 2, (name, errs[name])
            assert len(lines) == 1 and lines[0].startswith(f"htlab serve: --db {cases[name]}: "), (name, errs[name])
            assert "Traceback" not in errs[name] and not out
        if immutable:
            assert "readonly database" in errs["an immutable file"]
    finally:
        if immutable:  # (where chattr is missing or unsupported, the other two cases still run)
            _chattr("-i", locked)
