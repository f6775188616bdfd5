"""`Storage`: every read and write of htlab's database, one short transaction each.

The web process calls the read methods and the few small writes a request
needs (submit, cancel, delete); workers call the job-lifecycle writes. A
worker's writes are fenced by its attempt number: once a job has been
requeued, cancelled or claimed again, writes from the old attempt raise
`JobLost` instead of landing.
"""

from __future__ import annotations

import time
from pathlib import Path

from . import curves, evaluations, jobs, pieces, runs, studies
from .db import Database
from .errors import StorageError
from .jobs import ACTIVE, FINAL, JobLost
from .piece_store import PieceStore


class RunBusy(RuntimeError):
    """A run cannot be deleted while a queued or running job uses it."""

    def __init__(self, run_id: int, job_ids: list[int]):
        self.run_id, self.job_ids = run_id, job_ids
        super().__init__(f"run {run_id} is in use by job {', '.join(map(str, job_ids))}; cancel it first")


class Storage(PieceStore):
    def __init__(self, path: str | Path, **kw):
        self.path = Path(path)
        self.db = Database(self.path, **kw)

    @classmethod
    def open(cls, path: str | Path, **kw) -> Storage:
        return cls(path, **kw)

    def close(self) -> None:
        self.db.close()

    # ------------------------------------------------------------------ jobs: submit, read, cancel
    def create_job(self, kind: str, request: dict, *, plan: dict | None = None, runs_new: list[dict] | None = None,
                   run_ids: list[int] | None = None, episodes_total: int = 0, max_attempts: int = 3) -> dict:
        """Insert a queued job and its new runs in one transaction.

        `runs_new`: dicts with label, preset, tags, config, seed, code_version, episodes_total.
        In `plan["units"][i]["runs"]`, integers index into `runs_new` and are replaced by the new run ids.
        """
        now = time.time()
        plan = dict(plan or {})
        with self.db.write() as c:
            job_id = jobs.insert(c, kind, request, plan, [], episodes_total, max_attempts, now)
            new_ids = [runs.insert(c, job_id=job_id, now=now, **r) for r in (runs_new or [])]
            if "units" in plan:
                plan["units"] = [{**u, "runs": [new_ids[i] for i in u["runs"]]} for u in plan["units"]]
            all_ids = new_ids + [i for i in (run_ids or []) if i not in new_ids]
            jobs.update(c, job_id, now, plan=plan, run_ids=all_ids)
            return jobs.get(c, job_id)

    def get_job(self, job_id: int) -> dict | None:
        with self.db.read() as c:
            return jobs.get(c, job_id)

    def list_jobs(self, **kw) -> tuple[list[dict], int]:
        with self.db.read() as c:
            return jobs.select(c, **kw)

    def job_counts(self) -> dict[str, int]:
        with self.db.read() as c:
            return jobs.counts(c)

    def request_cancel(self, job_id: int) -> dict | None:
        """A queued job is cancelled at once; a running one is flagged for its worker. Final jobs are unchanged."""
        now = time.time()
        with self.db.write() as c:
            job = jobs.get(c, job_id)
            if job is None or job["status"] in FINAL:
                return job
            if job["status"] == "queued":
                jobs.update(c, job_id, now, status="cancelled", cancel_requested=now, finished_at=now, pid=None)
                runs.set_status(c, job["run_ids"], "cancelled", now, only_from=ACTIVE)
                pieces.close_job(c, job_id, now)  # a shutdown's leftovers
            elif job["cancel_requested"] is None:
                jobs.update(c, job_id, now, cancel_requested=now)
            return jobs.get(c, job_id)

    # ------------------------------------------------------------------ jobs: worker side
    def has_queued(self) -> bool:
        with self.db.read() as c:
            return jobs.has_queued(c)

    def claim_job(self, worker: str, pid: int) -> dict | None:
        if not self.has_queued():
            return None
        with self.db.write() as c:
            return jobs.claim(c, worker, pid, time.time())

    def heartbeat(self, job_id: int, attempt: int, pid: int | None = None) -> bool:
        """Returns whether cancel was requested."""
        now = time.time()
        with self.db.write() as c:
            job = jobs.fence(c, job_id, attempt)
            fields = {"heartbeat": now} if pid is None else {"heartbeat": now, "pid": pid}
            jobs.update(c, job_id, now, **fields)
            return job["cancel_requested"] is not None

    def record_progress(self, job_id: int, attempt: int, *, progress: float | None = None,
                        episodes_done: int | None = None, phase: str | None = None,
                        curves_new: dict[int, list[dict]] | None = None,
                        run_episodes: dict[int, int] | None = None) -> bool:
        """One training round: curve points, run and job progress and the heartbeat, atomically.
        Returns whether cancel was requested."""
        now = time.time()
        with self.db.write() as c:
            job = jobs.fence(c, job_id, attempt)
            runs.record_round(c, now, curves_new, run_episodes)
            fields: dict = {"heartbeat": now}
            if progress is not None:
                fields["progress"] = max(0.0, min(1.0, float(progress)))
            if episodes_done is not None:
                fields["episodes_done"] = int(episodes_done)
            if phase is not None:
                fields["phase"] = phase
            jobs.update(c, job_id, now, **fields)
            return job["cancel_requested"] is not None

    def start_runs(self, job_id: int, attempt: int, from_episode: dict[int, int],
                   checkpoint_dirs: dict[int, str], code_version: str | None = None, *,
                   piece: tuple[int, str] | None = None) -> None:
        """Runs about to train: status running, curve points after the resume point dropped. `piece`:
        (piece id, worker) of a piece of the job, which must still be that worker's (storage/pieces.py)."""
        now = time.time()
        with self.db.write() as c:
            _fence(c, job_id, attempt, piece)
            for rid, ep in from_episode.items():
                curves.truncate(c, rid, ep)
                extra = {"code_version": code_version} if code_version else {}
                runs.update(c, rid, now, status="running", episodes_done=ep, checkpoint_dir=checkpoint_dirs[rid],
                            checkpoint_episode=ep if ep else None, error=None, **extra)

    def add_job_runs(self, job_id: int, attempt: int, runs_new: list[dict]) -> list[int]:
        """Runs a running job plans for itself (a design search's halving rungs, known only once the earlier
        rung is evaluated): inserted under the job, appended to its run_ids and episodes_total."""
        now = time.time()
        with self.db.write() as c:
            job = jobs.fence(c, job_id, attempt)
            ids = [runs.insert(c, job_id=job_id, now=now, **r) for r in runs_new]
            jobs.update(c, job_id, now, run_ids=list(job["run_ids"]) + ids,
                        episodes_total=int(job["episodes_total"]) + sum(int(r["episodes_total"]) for r in runs_new))
            return ids

    def run_checkpointed(self, job_id: int, attempt: int, run_ids: list[int], episode: int, *,
                         piece: tuple[int, str] | None = None) -> None:
        now = time.time()
        with self.db.write() as c:
            _fence(c, job_id, attempt, piece)
            for rid in run_ids:
                runs.set_checkpoint(c, rid, episode, now)

    def finish_runs(self, job_id: int, attempt: int, summaries: dict[int, dict], status: str = "succeeded", *,
                    piece: tuple[int, str] | None = None) -> None:
        now = time.time()
        with self.db.write() as c:
            _fence(c, job_id, attempt, piece)
            for rid, patch in summaries.items():
                runs.merge_summary(c, rid, patch, now)
                runs.update(c, rid, now, status=status)

    def save_evaluation(self, job_id: int, attempt: int, run_id: int, *, protocol: dict, summary: dict,
                        trials: dict[str, list[dict]], code_version: str, run_summary: dict | None = None,
                        piece: tuple[int, str] | None = None) -> int:
        now = time.time()
        with self.db.write() as c:
            _fence(c, job_id, attempt, piece)
            eval_id = evaluations.insert(c, run_id=run_id, job_id=job_id, protocol=protocol, summary=summary,
                                         trials=trials, code_version=code_version, now=now)
            if run_summary is not None:
                runs.merge_summary(c, run_id, {**run_summary, "eval_id": eval_id}, now)
            return eval_id

    def save_study(self, job_id: int, attempt: int, name: str, quick: bool, results: dict) -> None:
        now = time.time()
        with self.db.write() as c:
            jobs.fence(c, job_id, attempt)
            studies.upsert(c, job_id, name, quick, results, now)

    def finish_job(self, job_id: int, attempt: int, status: str, *, error: str | None = None,
                   result: dict | None = None) -> None:
        if status not in FINAL:
            raise ValueError(f"status: must be one of {', '.join(FINAL)}")
        now = time.time()
        with self.db.write() as c:
            job = jobs.fence(c, job_id, attempt)
            fields: dict = {"status": status, "finished_at": now, "error": error, "heartbeat": now, "phase": None}
            if status == "succeeded":
                fields["progress"] = 1.0
                fields["episodes_done"] = job["episodes_total"]
            if result is not None:
                fields["result"] = {**job["result"], **result}
            jobs.update(c, job_id, now, **fields)
            pieces.close_job(c, job_id, now)  # whoever still runs a piece of it stops at its next write
            run_status = "succeeded" if status == "succeeded" else status
            runs.set_status(c, job["run_ids"], run_status, now, only_from=ACTIVE,
                            error=error if status == "failed" else None)

    def set_job_result(self, job_id: int, attempt: int, result: dict) -> None:
        now = time.time()
        with self.db.write() as c:
            job = jobs.fence(c, job_id, attempt)
            jobs.update(c, job_id, now, result={**job["result"], **result})

    def set_note(self, job_id: int, attempt: int, note: str) -> None:
        """The job's note (the API's `note`) outside a requeue, fenced by attempt like every worker write."""
        now = time.time()
        with self.db.write() as c:
            jobs.fence(c, job_id, attempt)
            jobs.update(c, job_id, now, note=note)

    def requeue_job(self, job_id: int, attempt: int, note: str, *, count_attempt: bool = False) -> None:
        """Give a held job back to the queue (its worker is shutting down); it resumes from its checkpoint."""
        now = time.time()
        with self.db.write() as c:
            job = jobs.fence(c, job_id, attempt)
            _requeue(c, job, note, now, count_attempt)

    # ------------------------------------------------------------------ recovery
    def running_jobs(self) -> list[dict]:
        with self.db.read() as c:
            return jobs.running(c)

    def recover_job(self, job_id: int, reason: str, *, attempt: int | None = None,
                    count_attempt: bool = True) -> str | None:
        """A running job whose worker is gone: cancelled if cancel was asked for, failed after its last
        attempt, else requeued. Returns the action taken, None if the job was not running (by `attempt`)."""
        now = time.time()
        with self.db.write() as c:
            job = jobs.get(c, job_id)
            if job is None or job["status"] != "running" or (attempt is not None and job["attempts"] != attempt):
                return None
            if job["cancel_requested"] is not None:
                jobs.update(c, job_id, now, status="cancelled", finished_at=now, note=reason)
                runs.set_status(c, job["run_ids"], "cancelled", now, only_from=ACTIVE)
                pieces.close_job(c, job_id, now)
                return "cancelled"
            if count_attempt and job["attempts"] >= job["max_attempts"]:
                err = f"{reason}; gave up after {job['attempts']} attempts"
                jobs.update(c, job_id, now, status="failed", finished_at=now, error=err)
                pieces.close_job(c, job_id, now)
                runs.set_status(c, job["run_ids"], "failed", now, only_from=ACTIVE, error=err)
                return "failed"
            note = (f"{reason}; requeued after attempt {job['attempts']} of {job['max_attempts']}, "
                    "resumes from its last checkpoint")
            _requeue(c, job, note, now, count_attempt)
            return "requeued"

    # ------------------------------------------------------------------ runs
    def get_run(self, run_id: int) -> dict | None:
        with self.db.read() as c:
            return runs.get(c, run_id)

    def get_runs(self, run_ids: list[int]) -> list[dict]:
        with self.db.read() as c:
            return runs.get_many(c, run_ids)

    def list_runs(self, **kw) -> tuple[list[dict], int]:
        """A page of runs and the count of all that match (filters and sorts: storage/runs.py select)."""
        with self.db.read() as c:
            return runs.select(c, **kw)

    def run_ids(self, *, limit: int, **filters) -> tuple[list[int], int]:
        """The ids of every run that matches the filters (storage/runs.py where), newest first, at most
        `limit` of them, and the count of all that match."""
        with self.db.read() as c:
            return runs.select_ids(c, limit=limit, **filters)

    def run_facets(self) -> dict[str, list[dict]]:
        with self.db.read() as c:
            return runs.facets(c)

    def edit_run(self, run_id: int, *, tags: list[str] | None = None, label: str | None = None) -> dict | None:
        """Set a run's tags and/or label (None: unchanged); the run as stored, None if it is not there."""
        fields = {k: v for k, v in (("tags", tags), ("label", label)) if v is not None}
        with self.db.write() as c:
            if fields and not runs.edit(c, run_id, time.time(), **fields):
                return None
            return runs.get(c, run_id)

    def delete_run(self, run_id: int) -> bool:
        with self.db.write() as c:
            busy = jobs.referencing_run(c, run_id, ACTIVE)
            if busy:
                raise RunBusy(run_id, busy)
            return runs.delete(c, run_id)

    def curve(self, run_id: int, after: int | None = None, limit: int | None = None) -> list[dict]:
        with self.db.read() as c:
            return curves.points(c, run_id, after, limit)

    def run_with_curve(self, run_id: int, after: int | None = None,
                       limit: int | None = None) -> tuple[dict | None, list[dict]]:
        """The run and its points in one snapshot (status and points agree)."""
        with self.db.read() as c:
            run = runs.get(c, run_id)
            return run, (curves.points(c, run_id, after, limit) if run else [])

    def evaluation(self, run_id: int, eval_id: int | None = None, with_trials: bool = True,
                   trial: int | None = None) -> dict | None:
        """A run's evaluation (the latest, or `eval_id`) with its trial rows per policy: every trial's, or
        only trial `trial`'s (the replay's line for one trial, without reading every row)."""
        with self.db.read() as c:
            ev = evaluations.get(c, eval_id) if eval_id is not None else evaluations.latest(c, run_id)
            if ev is None or ev["run_id"] != run_id:
                return None
            if with_trials:
                ev["trials"] = evaluations.trials(c, ev["id"], trial=trial)
            return ev

    def latest_trials(self, run_ids: list[int], policy: str = "team") -> dict[int, dict]:
        """Per run with an evaluation: its latest one (summary, protocol) with `policy`'s trials, one snapshot."""
        out = {}
        with self.db.read() as c:
            for rid in run_ids:
                ev = evaluations.latest(c, rid)
                if ev is not None:
                    ev["trials"] = evaluations.trials(c, ev["id"], policy).get(policy, [])
                    out[rid] = ev
        return out

    def evaluations_for_run(self, run_id: int) -> list[dict]:
        with self.db.read() as c:
            return evaluations.for_run(c, run_id)

    def evaluations_for_job(self, job_id: int, with_trials: bool = False) -> list[dict]:
        with self.db.read() as c:
            evs = evaluations.for_job(c, job_id)
            if with_trials:
                for ev in evs:
                    ev["trials"] = evaluations.trials(c, ev["id"])
            return evs

    # ------------------------------------------------------------------ studies
    def get_study(self, job_id: int) -> dict | None:
        with self.db.read() as c:
            return studies.get(c, job_id)

    def list_studies(self, limit: int = 100, offset: int = 0) -> tuple[list[dict], int]:
        with self.db.read() as c:
            return studies.select(c, limit, offset)

    # ------------------------------------------------------------------ maintenance
    def integrity_check(self) -> str:
        return self.db.integrity_check()

    def schema_version(self) -> int:
        return self.db.schema_version()

    def check_writable(self) -> None:
        """Raise StorageError unless the database accepts a write (read-only file, read-only mount, ...).
        Rewrites the schema version with its own value: a real write of the file header, nothing changes."""
        import sqlite3

        try:
            with self.db.write() as c:
                v = int(c.execute("PRAGMA user_version").fetchone()[0])
                c.execute(f"PRAGMA user_version={v}")
        except sqlite3.Error as e:
            raise StorageError(f"cannot write database {self.path}: {' '.join(str(e).split())}") from None


def _requeue(c, job: dict, note: str, now: float, count_attempt: bool) -> None:
    attempts = job["attempts"] if count_attempt else max(0, job["attempts"] - 1)
    jobs.update(c, job["id"], now, status="queued", pid=None, worker=None, heartbeat=None, note=note,
                attempts=attempts)
    runs.set_status(c, job["run_ids"], "queued", now, only_from=("running",))
    # the next claim of a shutdown's requeue has the same attempt number: it takes up the pieces left
    pieces.close_job(c, job["id"], now, keep=not count_attempt)


def _fence(c, job_id: int, attempt: int, piece: tuple[int, str] | None) -> dict:
    """A worker write's fence: the job's attempt, and for a piece of it the piece too (storage/pieces.py)."""
    job = jobs.fence(c, job_id, attempt)
    if piece is not None:
        pieces.fence(c, *piece)
    return job


__all__ = ["Storage", "JobLost", "RunBusy"]
