"""A training job stopped mid-way (worker crash, server shutdown) resumes from its checkpoint and ends with
exactly the curve and the result of an uninterrupted run: counter-based randomness plus checkpoints.

A restart from scratch would give the same curve (counter-based seeds), so every test here also watches
what the job reports (`Episodes`): after recovery the episodes done start at the checkpoint and never go
back. A checkpoint that cannot be used is never a silent restart (tests/server/test_resume_checkpoints.py)."""

from __future__ import annotations

import pytest
from server_helpers import drain, train_body

from server.jobs.context import StorageContext
from server.jobs.piece_context import PieceContext
from storage import Storage


class Episodes:
    """Every episode count the jobs write: the runs' at their (re)start and after each round, the job's."""

    def __init__(self, monkeypatch):
        self.log: list[tuple[str, int, int]] = []  # (what, run or job id, episodes)
        start, record, piece = Storage.start_runs, Storage.record_progress, Storage.record_piece

        def start_runs(st, job_id, attempt, from_episode, *a, **kw):
            self.log += [("start", rid, ep) for rid, ep in from_episode.items()]
            return start(st, job_id, attempt, from_episode, *a, **kw)

        def record_progress(st, job_id, attempt, **kw):
            self.log += [("run", rid, n) for rid, n in (kw.get("run_episodes") or {}).items()]
            if kw.get("episodes_done") is not None:
                self.log.append(("job", job_id, kw["episodes_done"]))
            return record(st, job_id, attempt, **kw)

        def record_piece(st, piece_id, worker, **kw):  # a piece of a study's: its runs' counts
            self.log += [("run", rid, n) for rid, n in (kw.get("run_episodes") or {}).items()]
            return piece(st, piece_id, worker, **kw)

        monkeypatch.setattr(Storage, "start_runs", start_runs)
        monkeypatch.setattr(Storage, "record_progress", record_progress)
        monkeypatch.setattr(Storage, "record_piece", record_piece)

    def of(self, what: str, key: int) -> list[int]:
        return [n for w, k, n in self.log if w == what and k == key]

    def clear(self) -> None:
        self.log.clear()


def never_back(counts: list[int], start: int) -> None:
    """From `start` on, forward only (a resumed attempt reports its checkpoint's episodes again first)."""
    assert counts and counts[0] >= start, (start, counts[:5])
    assert counts == sorted(counts), counts


class Crash(BaseException):  # noqa: N818 - not an Exception: nothing in the worker catches it, like SIGKILL
    pass


def _stop_after(monkeypatch, n_reports: int, action):
    """`action(ctx)` after the n-th round reported, by a whole job or by a piece of one (a study's units run
    as pieces, server/executors/farm.py)."""
    calls = {"n": 0}

    def patch(cls):
        real = cls.progress

        def progress(self, *a, **kw):
            out = real(self, *a, **kw)
            if kw.get("curves"):
                calls["n"] += 1
                if calls["n"] == n_reports:
                    action(self)
            return out

        monkeypatch.setattr(cls, "progress", progress)

    patch(StorageContext)
    patch(PieceContext)


def _reference(client, settings, body):
    """The same config trained without interruption, in its own job."""
    monkeypatch_free = client.post("/api/jobs", json=body).json()
    assert drain(settings) == ["succeeded"]
    return client.get(f"/api/runs/{monkeypatch_free['run_id']}/curve").json()["points"]


def test_crash_mid_training_resumes_from_the_last_checkpoint(client, settings, storage, monkeypatch):
    body = train_body(48, checkpoint_every=16, evaluation={"trials": 25})
    job = client.post("/api/jobs", json=body).json()

    def crash(ctx):
        raise Crash

    _stop_after(monkeypatch, 5, crash)  # 5 rounds = 40 episodes written, last checkpoint at 32
    with pytest.raises(Crash):
        drain(settings)
    monkeypatch.undo()
    assert storage.get_job(job["id"])["status"] == "running"  # what a killed worker leaves behind
    run = storage.get_run(job["run_id"])
    assert run["checkpoint_episode"] == 32 and len(storage.curve(job["run_id"])) == 40
    assert storage.recover_job(job["id"], "worker pid 0 is gone") == "requeued"
    seen = Episodes(monkeypatch)
    assert drain(settings) == ["succeeded"]
    monkeypatch.undo()
    got = client.get(f"/api/jobs/{job['id']}").json()
    assert got["attempts"] == 2 and "requeued" in got["note"] and "restarted" not in got["note"]
    assert seen.of("start", job["run_id"]) == [32]  # resumed at its checkpoint, not at 0
    never_back(seen.of("run", job["run_id"]), 40)
    never_back(seen.of("job", job["id"]), 32)
    resumed = client.get(f"/api/runs/{job['run_id']}/curve").json()["points"]
    assert [p["episode"] for p in resumed] == list(range(48))
    ref_job = client.post("/api/jobs", json=body).json()
    assert drain(settings) == ["succeeded"]
    assert resumed == client.get(f"/api/runs/{ref_job['run_id']}/curve").json()["points"]
    ev, ref_ev = (client.get(f"/api/runs/{r}/evaluation").json() for r in (job["run_id"], ref_job["run_id"]))
    assert ev["trials"] == ref_ev["trials"] and _steady(ev["summary"]) == _steady(ref_ev["summary"])


def _steady(summary: dict) -> dict:
    """An evaluation's summary without how long its potential took to solve, or whether it was cached."""
    pot = {k: v for k, v in summary.get("potential", {}).items() if k != "cached" and "seconds" not in k}
    return {**summary, "potential": pot}


def test_shutdown_checkpoints_and_requeues_without_using_an_attempt(client, settings, storage, monkeypatch):
    body = train_body(40, checkpoint_every=100)
    job = client.post("/api/jobs", json=body).json()
    _stop_after(monkeypatch, 3, lambda ctx: ctx.stopper.request("shutdown"))
    assert drain(settings) == ["requeued"]
    monkeypatch.undo()
    j = storage.get_job(job["id"])
    assert j["status"] == "queued" and j["attempts"] == 0 and "shutdown" in j["note"]
    run = storage.get_run(job["run_id"])
    assert run["status"] == "queued" and run["checkpoint_episode"] == 24  # saved on the way out
    seen = Episodes(monkeypatch)
    assert drain(settings) == ["succeeded"]
    monkeypatch.undo()
    assert seen.of("start", job["run_id"]) == [24]
    never_back(seen.of("run", job["run_id"]), 32)
    never_back(seen.of("job", job["id"]), 24)
    assert "restarted" not in (storage.get_job(job["id"])["note"] or "")
    resumed = client.get(f"/api/runs/{job['run_id']}/curve").json()["points"]
    assert resumed == _reference(client, settings, body)


def test_stacked_group_resumes_together(client, settings, storage, monkeypatch):
    cfg = train_body()["config"]
    body = {"kind": "study", "name": "pair", "evaluation": {"trials": 10}, "checkpoint_every": 8, "configs": [
        {"preset": "fig4-nh1", "episodes": 32, "num_envs": 8, "config": cfg, "seed": s} for s in (0, 1)]}
    job = client.post("/api/jobs", json=body).json()

    def crash(ctx):
        raise Crash

    _stop_after(monkeypatch, 3, crash)
    with pytest.raises(Crash):
        drain(settings)
    monkeypatch.undo()
    storage.recover_job(job["id"], "gone")
    seen = Episodes(monkeypatch)
    assert drain(settings) == ["succeeded"]
    monkeypatch.undo()
    for rid in job["run_ids"]:  # 3 rounds of 8 written, the checkpoint at 16: both runs resume there
        assert seen.of("start", rid) == [16]
        never_back(seen.of("run", rid), 24)
    never_back(seen.of("job", job["id"]), 32)  # the job counts both runs' episodes
    curves = [client.get(f"/api/runs/{r}/curve").json()["points"] for r in job["run_ids"]]
    assert all([p["episode"] for p in c] == list(range(32)) for c in curves)
    assert curves[0] != curves[1]  # two seeds
    ref = _reference(client, settings, train_body(32, seed=1))
    assert curves[1] == ref  # stacked or alone, resumed or not: the same run
