"""How a job ends: the one state machine shared by the local worker (`worker.Worker.run_one`) and the Ray
driver (`ray.driver.JobDriver.run`).

`run_job` runs a claimed job's body and records what came of it:

  body returns            -> succeeded (with its result)
  Cancelled               -> cancelled
  Interrupted             -> requeued, no attempt used (the worker or server is shutting down)
  the database refused a write (a full disk, a read-only file, a locked database), or a checkpoint
  write hit a full or read-only disk
                          -> requeued with the attempt counted (it resumes from its checkpoint), or failed
                             with the reason on its last attempt; the caller then backs off
  anything else           -> failed, with a one-line error
  JobLost (the job was taken away: cancelled while queued, recovered elsewhere) -> "lost", nothing written

Recording the outcome is retried with a growing delay while the database refuses writes (`Backoff`);
only a shutdown gives up, leaving the job `running` for recovery to requeue.

`run_piece` is the same for a piece of another worker's job (server/executors/farm.py): done, cancelled,
requeued (shutdown: no try used; a refused write: a try used), failed (the job's coordinator fails the job
with its error), or lost (its job ended or it was taken back).
"""

from __future__ import annotations

import contextlib
import errno
import logging
import sqlite3
import time
import traceback
from collections.abc import Callable

from storage import JobLost, Storage, StorageError

from ..jobs import Cancelled, Interrupted
from ..jobs.context import one_line

log = logging.getLogger("htlab.outcome")
# A full disk or a read-only database is no fault of the job: it is requeued (an attempt used), the worker backs off.
STORAGE_ERRORS = (sqlite3.OperationalError, StorageError)
DISK_ERRNOS = (errno.ENOSPC, errno.EROFS, errno.EDQUOT, errno.EIO)  # checkpoint writes on a full or read-only disk
MAX_BACKOFF = 30.0  # seconds between tries while the database refuses writes


def storage_trouble(e: BaseException) -> bool:
    """Whether `e` says the database or the disk refused a write (not the job's fault)."""
    return isinstance(e, STORAGE_ERRORS) or (isinstance(e, OSError) and e.errno in DISK_ERRNOS)


class Backoff:
    """Waits while storage refuses writes. `sleep` is looked up on every call (tests count the waits);
    `failed` says whether the last job met a refused write, so its worker backs off before the next claim."""

    def __init__(self, poll_interval: float, shutting_down: Callable[[], bool], who: str,
                 sleep: Callable[[float], None] | None = None):
        self.poll_interval, self.shutting_down, self.who = poll_interval, shutting_down, who
        self.sleep = sleep or self.wait
        self.failed = False

    def delay(self, trouble: int) -> float:
        """Seconds to wait after `trouble` storage failures in a row: 2.5, 5, 10, 20, 30, 30, ... by default."""
        return min(MAX_BACKOFF, 5 * self.poll_interval * 2 ** max(0, trouble - 1))

    def wait(self, seconds: float) -> None:
        """Sleep, waking early on shutdown (a cancel flag does not cut it short)."""
        end = time.monotonic() + seconds
        while not self.shutting_down() and (left := end - time.monotonic()) > 0:
            time.sleep(min(0.2, left))

    def write(self, write: Callable[[], object]) -> bool:
        """Record a job's outcome, retrying while the database refuses writes (JobLost propagates).
        Gives up only on shutdown: the job is then still `running`, and recovery requeues it."""
        delay = self.poll_interval
        while True:
            try:
                write()
                return True
            except STORAGE_ERRORS as e:
                self.failed = True
                if self.shutting_down():
                    log.error("%s: cannot record a job's outcome (%s); leaving it to recovery", self.who,
                              one_line(e))
                    return False
                log.warning("%s: cannot record a job's outcome (%s); retrying in %.1f s", self.who, one_line(e),
                            delay)
                self.sleep(delay)
                delay = min(MAX_BACKOFF, delay * 2)


def run_job(storage: Storage, job: dict, body: Callable[[], dict], backoff: Backoff, *, interrupted_note: str,
            max_attempts: int) -> str:
    """Run `body()` for the claimed `job` and record its outcome (see the module docstring). Returns
    succeeded | cancelled | requeued | failed | lost."""
    jid, attempt, who = job["id"], job["attempts"], backoff.who
    backoff.failed = False
    try:
        try:
            result = body()
            backoff.write(lambda: storage.finish_job(jid, attempt, "succeeded", result=result))
            return "succeeded"
        except Cancelled:
            backoff.write(lambda: storage.finish_job(jid, attempt, "cancelled"))
            return "cancelled"
        except Interrupted:
            backoff.write(lambda: storage.requeue_job(jid, attempt, interrupted_note, count_attempt=False))
            return "requeued"
        except JobLost:
            raise
        except Exception as e:
            if storage_trouble(e):
                return _storage_failure(storage, job, e, backoff, job.get("max_attempts") or max_attempts)
            log.error("%s: job %s failed:\n%s", who, jid, traceback.format_exc())
            err = one_line(e)
            backoff.write(lambda: storage.finish_job(jid, attempt, "failed", error=err))
            return "failed"
    except JobLost:
        log.warning("%s: job %s was taken away (cancelled or recovered)", who, jid)
        return "lost"


def _storage_failure(storage: Storage, job: dict, e: BaseException, backoff: Backoff, most: int) -> str:
    """The database refused a write mid-job: requeue it (it resumes from its checkpoint) or, on its last
    attempt, fail it with the reason. Never a crash: the caller backs off and goes on."""
    jid, attempt = job["id"], job["attempts"]
    backoff.failed = True
    reason = f"storage unavailable: {' '.join(str(e).split())}"
    log.error("%s: job %s: %s", backoff.who, jid, reason)
    if attempt >= most:
        backoff.write(lambda: storage.finish_job(jid, attempt, "failed",
                                                 error=f"{reason}; gave up after {attempt} attempts"))
        return "failed"
    backoff.write(lambda: storage.requeue_job(
        jid, attempt, f"{reason}; requeued after attempt {attempt} of {most}, resumes from its last checkpoint",
        count_attempt=True))
    return "requeued"


PIECE_INTERRUPTED = "worker stopped (server shutdown); the piece resumes from its last checkpoint"


def run_piece(storage: Storage, piece: dict, worker: str, body: Callable[[], dict], backoff: Backoff) -> str:
    """Run `body()` for a claimed piece of another worker's job and record how it ended, as `run_job` does for
    a job: done (with its result) | cancelled (its job is being cancelled) | requeued (shutdown: no try
    used; the database refused a write: a try used, it fails after max_attempts) | failed (its one-line error;
    the job's coordinator then fails the job with it) | lost (its job ended or it was taken back: the
    worker just lets it go)."""
    pid, who = int(piece["id"]), backoff.who
    backoff.failed = False

    def release() -> None:
        with contextlib.suppress(JobLost, *STORAGE_ERRORS):
            storage.finish_piece(pid, worker, "cancelled")

    try:
        try:
            result = body()
            backoff.write(lambda: storage.finish_piece(pid, worker, "done", result=result))
            return "done"
        except Cancelled:
            backoff.write(lambda: storage.finish_piece(pid, worker, "cancelled"))
            return "cancelled"
        except Interrupted:
            backoff.write(lambda: storage.requeue_piece(pid, worker, PIECE_INTERRUPTED))
            return "requeued"
        except JobLost:
            raise
        except Exception as e:
            if storage_trouble(e):
                backoff.failed = True
                reason = f"storage unavailable: {' '.join(str(e).split())}"
                log.error("%s: piece %s of job %s: %s", who, pid, piece["job_id"], reason)
                backoff.write(lambda: storage.recover_pieces(reason, worker=worker, piece_id=pid))
                return "requeued"
            log.error("%s: piece %s of job %s failed:\n%s", who, pid, piece["job_id"], traceback.format_exc())
            err = one_line(e)
            backoff.write(lambda: storage.finish_piece(pid, worker, "failed", error=err))
            return "failed"
    except JobLost:
        release()  # told to stop (its job ended, or was requeued): it is no longer anyone's work
        log.warning("%s: piece %s of job %s was taken away", who, pid, piece["job_id"])
        return "lost"
