"""A checkpoint that cannot be used is never a silent restart from scratch (issue 23, item 3): a torn or a
foreign checkpoint restarts its group from episode 0 and the job says so ("restarted from episode 0:
<reason>", its `note`, shown beside its status); anything else that goes wrong while loading one is not
caught there and ends the attempt with its own error."""

from __future__ import annotations

import errno
import json

import pytest
from server_helpers import drain, train_body

from core.learning import checkpoint
from server.jobs import resume as resume_mod
from server.jobs.context import StorageContext
from server.jobs.piece_context import PieceContext

RESTARTED = "restarted from episode 0: "


class Crash(BaseException):  # noqa: N818 - like SIGKILL: nothing in the worker catches it
    pass


def _crashed_job(client, settings, storage, monkeypatch, body=None, rounds=3):
    """A job whose worker died after `rounds` rounds (checkpoint at 16), recovered and queued again."""
    job = client.post("/api/jobs", json=body or train_body(32, checkpoint_every=16)).json()
    calls = {"n": 0}
    for cls in (StorageContext, PieceContext):  # a train job's rounds, or a study's pieces'
        def progress(self, *a, real=cls.progress, **kw):
            out = real(self, *a, **kw)
            if kw.get("curves"):
                calls["n"] += 1
                if calls["n"] == rounds:
                    raise Crash
            return out

        monkeypatch.setattr(cls, "progress", progress)
    with pytest.raises(Crash):
        drain(settings)
    monkeypatch.undo()
    assert storage.get_run(job["run_ids"][0])["checkpoint_episode"] == 16
    assert storage.recover_job(job["id"], "worker pid 0 is gone") == "requeued"
    return job


def _finish(storage, settings, job) -> dict:
    assert drain(settings) == ["succeeded"]
    j = storage.get_job(job["id"])
    assert [p["episode"] for p in storage.curve(job["run_ids"][0])] == list(range(32))
    return j


TORN = {
    "state.pt cut short": ("state.pt", lambda b: b[: len(b) // 2], "state.pt cannot be read (RuntimeError"),
    "state.pt empty": ("state.pt", lambda b: b"", "state.pt cannot be read (EOFError"),
    "state.pt garbage": ("state.pt", lambda b: b"\x80\x02garbage" * 50, "state.pt cannot be read (Unpickling"),
    "config.json cut short": ("config.json", lambda b: b[:30], "config.json is torn (JSONDecodeError"),
    "config.json not a checkpoint's": ("config.json", lambda b: b"[1, 2]", "config.json is not a checkpoint's"),
}


@pytest.mark.parametrize("case", list(TORN))
def test_a_torn_checkpoint_restarts_from_zero_and_says_so(client, settings, storage, monkeypatch, case):
    job = _crashed_job(client, settings, storage, monkeypatch)
    name, tear, reason = TORN[case]
    rid = job["run_ids"][0]
    f = settings.run_dir(rid) / name
    f.write_bytes(tear(f.read_bytes()))
    j = _finish(storage, settings, job)
    assert j["note"].startswith(f"{RESTARTED}run {rid}: {reason}"), j["note"]
    assert "\n" not in j["note"]


def test_a_foreign_checkpoint_restarts_from_zero_and_names_what_differs(client, settings, storage, monkeypatch):
    job = _crashed_job(client, settings, storage, monkeypatch)
    rid = job["run_ids"][0]
    d = settings.run_dir(rid)
    doc = json.loads((d / checkpoint.CONFIG).read_text())
    doc["config"]["seed"] += 1  # another run's checkpoint, as a leftover or an edited file would be
    (d / checkpoint.CONFIG).write_text(json.dumps(doc))
    j = _finish(storage, settings, job)
    assert j["note"] == f"{RESTARTED}run {rid}: the checkpoint is of another config (seed differs)"
    doc["config"]["seed"] -= 1
    doc["run_id"] = rid + 7
    job2 = _crashed_job(client, settings, storage, monkeypatch)
    d2 = settings.run_dir(job2["run_ids"][0])
    (d2 / checkpoint.CONFIG).write_text(json.dumps({**json.loads((d2 / checkpoint.CONFIG).read_text()),
                                                    "run_id": 999}))
    j2 = _finish(storage, settings, job2)
    assert j2["note"] == f"{RESTARTED}run {job2['run_ids'][0]}: the checkpoint in its directory is run 999's"


def test_a_missing_checkpoint_the_database_knows_of_is_a_restart_it_says(client, settings, storage, monkeypatch):
    job = _crashed_job(client, settings, storage, monkeypatch)
    settings.files.delete(job["run_ids"][0])
    j = _finish(storage, settings, job)
    assert j["note"] == f"{RESTARTED}the checkpoint of run {job['run_ids'][0]} (episode 16) is missing"


def test_stacked_checkpoints_at_different_episodes_restart_and_say_so(client, settings, storage, monkeypatch):
    body = {"kind": "study", "name": "pair", "evaluation": {"trials": 10}, "checkpoint_every": 16, "configs": [
        {**{k: v for k, v in train_body(32).items() if k != "kind"}, "seed": s} for s in (0, 1)]}
    job = _crashed_job(client, settings, storage, monkeypatch, body)
    d0, d1 = (settings.run_dir(r) for r in job["run_ids"])
    doc = json.loads((d1 / checkpoint.CONFIG).read_text())
    (d1 / checkpoint.CONFIG).write_text(json.dumps({**doc, "episodes_done": 8}))
    assert drain(settings) == ["succeeded"]
    assert storage.get_job(job["id"])["note"] == (f"{RESTARTED}the checkpoints of the stacked group are at "
                                                   "different episodes (8, 16)")
    assert d0.exists()


def test_what_a_torn_checkpoint_does_not_raise_is_not_swallowed(client, settings, storage, monkeypatch):
    job = _crashed_job(client, settings, storage, monkeypatch)

    def eio(_d):
        raise OSError(errno.EIO, "Input/output error")

    monkeypatch.setattr(resume_mod.checkpoint, "load_state", eio)
    assert drain(settings, max_jobs=1) == ["requeued"]  # a disk error: outcome.py requeues it with the reason
    j = storage.get_job(job["id"])
    assert j["status"] == "queued" and "Input/output error" in j["note"] and RESTARTED not in j["note"]
    assert storage.get_run(job["run_ids"][0])["checkpoint_episode"] == 16  # nothing trained over it

    def bug(_d):
        raise ZeroDivisionError("a bug")

    monkeypatch.setattr(resume_mod.checkpoint, "load_state", bug)
    assert drain(settings) == ["failed"]
    assert storage.get_job(job["id"])["error"] == "ZeroDivisionError: a bug"
