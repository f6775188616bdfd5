"""A server stopped mid-job and started again: no job is left running forever, no finished run is lost,
the interrupted run resumes from its checkpoint, and the database passes PRAGMA integrity_check.

Two stops in a row on the same database: the server alone SIGKILLed (its worker notices, checkpoints,
requeues the job and exits: no orphan), then the worker and the server both SIGKILLed (the job stays
`running` in the database until the next start-up recovers it)."""

from __future__ import annotations

import os
import signal
import sqlite3

import pytest
from server_helpers import Serve, train_body, wait_for, wait_gone

from storage import Storage

pytestmark = pytest.mark.slow
EPISODES = 800
# The long job plays episodes without gradient updates (the checkpoint still holds replay memory and counters):
# the machinery under test is the same, the job just goes faster.
NO_UPDATES = {"learner": {"learning_starts": 1_000_000, "buffer_size": 2000, "hidden": [16]}}


def _job(c, jid):
    return c.get(f"/api/jobs/{jid}").json()


def _snapshot(c, rid):
    run = c.get(f"/api/runs/{rid}").json()
    return run, c.get(f"/api/runs/{rid}/curve").json()["points"], c.get(f"/api/runs/{rid}/evaluation").json()


def _integrity(db) -> str:
    con = sqlite3.connect(db)
    try:
        return con.execute("PRAGMA integrity_check").fetchone()[0]
    finally:
        con.close()


def test_restart_after_kills_loses_nothing(tmp_path):
    db = tmp_path / "htlab.sqlite"
    with Serve(tmp_path, db=db, workers=1, checkpoint_every=16) as s1:
        c = s1.client
        done = c.post("/api/jobs", json=train_body(24, label="done", evaluation={"trials": 30})).json()
        wait_for(lambda: _job(c, done["id"])["status"] == "succeeded", what="the first job")
        before = _snapshot(c, done["run_id"])
        mid = c.post("/api/jobs", json={**train_body(EPISODES, label="mid"), "config": NO_UPDATES}).json()
        wait_for(lambda: (c.get(f"/api/runs/{mid['run_id']}").json()["checkpoint_episode"] or 0) >= 32,
                 what="a checkpoint of the long job")
        worker = _job(c, mid["id"])["pid"]
        assert worker in s1.worker_pids
        s1.kill()  # 1. the server alone dies
        # it notices at once (PR_SET_PDEATHSIG), checkpoints, requeues and exits; at a lower priority than
        # the test's own processes (os.nice) that can take long on a busy machine, so the wait ends on a
        # stuck worker (asleep, no CPU used for a minute), not on a slow one
        wait_gone(worker, "the orphaned worker to exit", log=s1.output)

    st = Storage(db)
    j = st.get_job(mid["id"])
    assert j["status"] in ("queued", "running")  # requeued by the exiting worker (or recovered on start-up)
    first_stop = st.get_run(mid["run_id"])["checkpoint_episode"]
    st.close()
    assert _integrity(db) == "ok"

    with Serve(tmp_path, db=db, workers=1, checkpoint_every=16) as s2:
        c = s2.client
        assert _job(c, mid["id"])["status"] in ("queued", "running")
        wait_for(lambda: (c.get(f"/api/runs/{mid['run_id']}").json()["checkpoint_episode"] or 0) >= first_stop + 32,
                 what="the resumed job to checkpoint again")
        j = _job(c, mid["id"])
        assert j["status"] == "running" and j["episodes_done"] < EPISODES
        os.kill(j["pid"], signal.SIGKILL)  # 2. worker and server die at once
        s2.kill()

    st = Storage(db)
    assert st.get_job(mid["id"])["status"] in ("running", "queued")
    st.close()
    assert _integrity(db) == "ok"

    with Serve(tmp_path, db=db, workers=1, checkpoint_every=16) as s3:
        c = s3.client
        assert _job(c, mid["id"])["status"] != "running" or _job(c, mid["id"])["pid"] in s3.worker_pids
        final = wait_for(lambda: (j := _job(c, mid["id"]))["status"] not in ("queued", "running") and j,
                         timeout=240, what="the long job to finish after the restarts")
        assert final["status"] == "succeeded", final
        assert final["attempts"] >= 2 and final["note"]
        points = c.get(f"/api/runs/{mid['run_id']}/curve").json()["points"]
        assert [p["episode"] for p in points] == list(range(EPISODES))  # resumed, no gaps, no duplicates
        after = _snapshot(c, done["run_id"])
        assert after == before  # the finished run is intact
        counts = c.get("/api/health").json()["jobs"]
        assert counts["running"] == 0 and counts["queued"] == 0
        assert s3.stop(signal.SIGTERM) == 0
    assert _integrity(db) == "ok"
