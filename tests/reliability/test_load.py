"""Load: 50 concurrent clients read runs, curves and CSVs of a real `htlab serve` while two jobs write.
No request fails, none says "database is locked". Latencies are printed, not asserted (docs/reliability.md
has the numbers; `python -m bench.load` measures them)."""

from __future__ import annotations

import pytest
from server_helpers import Serve

from bench.load import prepare, report, run_load

pytestmark = pytest.mark.slow
CLIENTS, REQUESTS = 50, 12


def test_50_clients_read_while_two_jobs_write_without_a_single_failure(tmp_path):
    with Serve(tmp_path, workers=2, checkpoint_every=400) as s:
        c = s.client
        w = prepare(c, done_episodes=48, writer_episodes=100_000, trials=50)
        before = {j: c.get(f"/api/jobs/{j}").json()["episodes_done"] for j in w.live_jobs}
        res = run_load(s.url, w, clients=CLIENTS, requests=REQUESTS, timeout=30)
        after = {j: c.get(f"/api/jobs/{j}").json() for j in w.live_jobs}
        print("\n" + report({**res.summary()}, CLIENTS, 2))
        assert res.failures == [], res.failures[:10]
        assert res.count == CLIENTS * REQUESTS
        # the writers really wrote during the load, and are still healthy
        assert all(after[j]["status"] == "running" and after[j]["episodes_done"] > before[j] for j in w.live_jobs)
        for j in w.live_jobs:
            assert c.post(f"/api/jobs/{j}/cancel").status_code == 200
        log = s.output()
        assert "locked" not in log and "Traceback" not in log, log


def test_with_every_worker_busy_nothing_fails_and_every_job_finishes(tmp_path):
    """bench/load.py's `--busy all` (htlab bench --only load): a study of one run per worker, sized to outlast
    the load, ends by itself after it."""
    from bench.load import measure

    with Serve(tmp_path, workers=2, checkpoint_every=400) as s:
        # the study outlasts the 3 s of load by about 6 s (the bench keeps 30 s: a full measurement)
        summary = measure(s.url, clients=8, seconds=3.0, busy="all", workers=2, margin=6.0)
        print("\n" + report(summary, 8, 2))
        assert summary["failures"] == 0, summary["failure_samples"]
        assert summary["every_job_finished"] and [w["status"] for w in summary["writers"]] == ["succeeded"]
        assert summary["requests"] > 0 and set(summary["latency_ms"]) >= {"all", "compare", "jobs"}
        log = s.output()
        assert "locked" not in log and "Traceback" not in log, log
