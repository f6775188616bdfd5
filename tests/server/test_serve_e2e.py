"""Against a real `htlab serve` process: a small train job's progress and curve grow live, another job is
cancelled while running, the CSVs match the JSON, and Ctrl-C stops the server and every worker."""

from __future__ import annotations

import math
import signal
import time

import pytest
from server_helpers import Serve, num, parse_csv, pid_alive, train_body, wait_for

pytestmark = pytest.mark.slow


def test_serve_train_watch_cancel_download_stop(tmp_path):
    with Serve(tmp_path, workers=2, checkpoint_every=200) as s:
        c = s.client
        assert c.get("/").status_code == 200 and c.get("/static/plotly.min.js").status_code == 200
        long = c.post("/api/jobs", json=train_body(20_000, label="long")).json()
        small = c.post("/api/jobs", json=train_body(1600, label="small", seed=4,
                                                     evaluation={"trials": 100})).json()
        assert long["status"] == small["status"] == "queued"

        # Watch the small job: progress rises, the curve grows while it runs, ?after= gives only new points.
        # Meanwhile, cancel the long job as soon as it is really training.
        seen_progress, live_batches, points, last, cancelled_at = [], 0, [], None, None
        while True:
            job = c.get(f"/api/jobs/{small['id']}").json()
            params = {} if last is None else {"after": last}
            cur = c.get(f"/api/runs/{small['run_id']}/curve", params=params).json()
            if cur["points"]:
                assert cur["points"][0]["episode"] == (0 if last is None else last + 1)
                points += cur["points"]
                last = cur["last_episode"]
                live_batches += job["status"] == "running"
            seen_progress.append(job["progress"])
            if cancelled_at is None:
                lj = c.get(f"/api/jobs/{long['id']}").json()
                if lj["status"] == "running" and lj["episodes_done"] > 0:
                    assert lj["pid"] in s.worker_pids
                    r = c.post(f"/api/jobs/{long['id']}/cancel")
                    assert r.status_code == 200 and r.json()["cancel_requested"]
                    cancelled_at = lj["episodes_done"]
            if job["status"] in ("succeeded", "failed", "cancelled"):
                break
            if job["status"] == "running":
                assert job["pid"] in s.worker_pids and job["episodes_total"] == 1600
                assert job["elapsed"] is not None and job["elapsed"] >= 0
            time.sleep(0.05)
        assert job["status"] == "succeeded", job
        assert seen_progress == sorted(seen_progress) and seen_progress[-1] == 1.0
        assert any(0 < p < 1 for p in seen_progress)
        assert live_batches >= 2  # points arrived while the job was running, in more than one batch
        if cancelled_at is None:  # the small job was quicker than the long one's first round
            wait_for(lambda: c.get(f"/api/jobs/{long['id']}").json()["episodes_done"] > 0, what="the long job")
            assert c.post(f"/api/jobs/{long['id']}/cancel").json()["cancel_requested"]
        done = wait_for(lambda: (j := c.get(f"/api/jobs/{long['id']}").json())["status"] != "running" and j,
                        what="the cancel to take effect")
        assert done["status"] == "cancelled" and done["pid"] is None and done["episodes_done"] < 20_000
        assert c.get(f"/api/runs/{long['run_id']}").json()["status"] == "cancelled"
        assert all(w["alive"] for w in c.get("/api/health").json()["executor"]["workers"])  # cooperative stop

        tail = c.get(f"/api/runs/{small['run_id']}/curve", params={"after": last}).json()["points"]
        points += tail
        full = c.get(f"/api/runs/{small['run_id']}/curve").json()["points"]
        assert [p["episode"] for p in full] == list(range(1600))
        assert [(p["episode"], p["system_score"]) for p in points] == [(p["episode"], p["system_score"]) for p in full]

        # CSV downloads agree with the JSON, row for row.
        r = c.get(f"/api/runs/{small['run_id']}/curve.csv")
        assert "attachment" in r.headers["content-disposition"] and "small" in r.headers["content-disposition"]
        rows = parse_csv(r.text)
        assert len(rows) == len(full)
        for row, p in zip(rows, full, strict=True):
            assert int(row["episode"]) == p["episode"] and num(row["system_score"]) == p["system_score"]
            assert math.isclose(num(row["system_score_mean20"]), p["system_score_mean"], rel_tol=1e-12)
        ev = c.get(f"/api/runs/{small['run_id']}/evaluation").json()
        rows = parse_csv(c.get(f"/api/runs/{small['run_id']}/evaluation.csv").text)
        team = [r for r in rows if r["policy"] == "team"]
        assert [num(r["score"]) for r in team] == [t["score"] for t in ev["trials"]] and len(team) == 100
        assert {r["policy"] for r in rows} == {"team", *ev["baseline_trials"]}
        ids = f"{small['run_id']},{long['run_id']}"
        cmp = c.get("/api/compare", params={"runs": ids}).json()
        rows = parse_csv(c.get("/api/compare.csv", params={"runs": ids}).text)
        assert len(rows) == len(cmp["episode"]) == 1600
        key = f"run{long['run_id']}_system_score"
        assert [num(r[key]) for r in rows] == cmp["series"][1]["system_score"]
        runs = c.get("/api/runs", params={"status": "succeeded"}).json()
        assert [r["id"] for r in runs["items"]] == [small["run_id"]]
        assert runs["items"][0]["summary"]["eval_trials"] == 100

        # Ctrl-C: the server and every worker it started stop.
        workers = list(s.worker_pids)
        assert s.stop(signal.SIGINT) == 0
        wait_for(lambda: not any(pid_alive(p) for p in workers), 30, what="the workers to exit")


def test_serve_rejects_a_bad_db_path(tmp_path):
    import subprocess
    import sys

    r = subprocess.run([sys.executable, "-m", "server.cli", "serve", "--db", str(tmp_path / "no" / "x.sqlite"),
                        "--port", "1"], capture_output=True, text=True, timeout=120)
    assert r.returncode == 2 and "does not exist" in r.stderr and "Traceback" not in r.stderr
