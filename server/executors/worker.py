"""A local worker process: `python -m server.executors.worker --settings JSON --worker-id ID --parent PID`.

Claims queued jobs from SQLite one at a time and runs them. A heartbeat thread
keeps the job's heartbeat fresh and watches for cancel requests and for the
parent's death (also PR_SET_PDEATHSIG on Linux), so no worker outlives its
server. SIGTERM means "shut down": training stops at the next round boundary,
checkpoints, and the job goes back to the queue; SIGUSR1 means "your job was
cancelled" (sent by the heartbeat thread to interrupt long evaluations).
"""

from __future__ import annotations

import argparse
import contextlib
import ctypes
import errno
import logging
import os
import signal
import sqlite3
import sys
import threading
import time
import traceback

from storage import JobLost, Storage, StorageError

from ..jobs import Cancelled, Interrupted, StorageContext, execute
from ..jobs.context import Stopper
from ..settings import Settings
from ..versioning import code_version

log = logging.getLogger("htlab.worker")
# A full disk or a read-only database is no fault of the job: it is requeued (an attempt used), the worker backs off.
STORAGE_ERRORS = (sqlite3.OperationalError, StorageError)
DISK_ERRNOS = (errno.ENOSPC, errno.EROFS, errno.EDQUOT, errno.EIO)  # checkpoint writes on a full or read-only disk
MAX_BACKOFF = 30.0  # seconds between tries while the database refuses writes


def set_parent_death_signal(sig: int = signal.SIGTERM) -> None:
    if not sys.platform.startswith("linux"):
        return
    with contextlib.suppress(OSError, AttributeError):
        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, int(sig), 0, 0, 0)  # PR_SET_PDEATHSIG


def one_line(e: BaseException) -> str:
    msg = " ".join(str(e).split())
    return f"{type(e).__name__}: {msg}" if msg else type(e).__name__


class Worker:
    def __init__(self, settings: Settings, worker_id: str, parent: int | None):
        self.settings, self.worker_id, self.parent = settings, worker_id, parent
        self.stopper = Stopper()
        self.storage = Storage.open(settings.db_path)
        self.job: dict | None = None
        self.cancel_for: int | None = None
        self.storage_failed = False  # the last job stopped because the database refused a write
        self._lock = threading.Lock()

    # -- heartbeat thread
    def _beat(self) -> None:
        while True:
            if self.parent and os.getppid() != self.parent:
                log.warning("%s: server (pid %s) is gone; stopping", self.worker_id, self.parent)
                os.kill(os.getpid(), signal.SIGTERM)
                self.parent = None
            with self._lock:
                job = self.job
            if job is not None:
                try:
                    if self.storage.heartbeat(job["id"], job["attempts"]) and self.stopper.reason is None:
                        self.cancel_for = job["id"]
                        os.kill(os.getpid(), signal.SIGUSR1)  # interrupt the main thread promptly
                except JobLost:
                    pass
                except Exception as e:  # a transient database error must not kill the heartbeat
                    log.warning("%s: heartbeat failed: %s", self.worker_id, one_line(e))
            time.sleep(self.settings.heartbeat_every)

    def _on_cancel_signal(self, *_) -> None:
        job = self.job
        if job is not None and job["id"] == self.cancel_for:
            self.stopper.request("cancel")

    def run_one(self, job: dict) -> str:
        ctx = StorageContext(self.storage, job, self.settings, self.stopper, code_version())
        jid, attempt = job["id"], job["attempts"]
        log.info("%s: job %s (%s) attempt %s", self.worker_id, jid, job["kind"], attempt)
        self.storage_failed = False
        try:
            try:
                result = execute(ctx)
                self._settle(lambda: self.storage.finish_job(jid, attempt, "succeeded", result=result))
                return "succeeded"
            except Cancelled:
                self._settle(lambda: self.storage.finish_job(jid, attempt, "cancelled"))
                return "cancelled"
            except Interrupted:
                self._settle(lambda: self.storage.requeue_job(jid, attempt, "worker stopped (server shutdown); "
                                                              "resumes from its last checkpoint", count_attempt=False))
                return "requeued"
            except JobLost:
                raise
            except STORAGE_ERRORS as e:
                return self._storage_failure(job, e)
            except Exception as e:
                if isinstance(e, OSError) and e.errno in DISK_ERRNOS:
                    return self._storage_failure(job, e)
                log.error("%s: job %s failed:\n%s", self.worker_id, jid, traceback.format_exc())
                err = one_line(e)
                self._settle(lambda: self.storage.finish_job(jid, attempt, "failed", error=err))
                return "failed"
        except JobLost:
            log.warning("%s: job %s was taken away (cancelled or recovered)", self.worker_id, jid)
            return "lost"

    def _storage_failure(self, job: dict, e: BaseException) -> str:
        """The database refused a write mid-job: requeue it (it resumes from its checkpoint) or, on its last
        attempt, fail it with the reason. Never a crash: the worker backs off and goes on."""
        jid, attempt, most = job["id"], job["attempts"], job.get("max_attempts") or self.settings.max_attempts
        self.storage_failed = True
        reason = f"storage unavailable: {' '.join(str(e).split())}"
        log.error("%s: job %s: %s", self.worker_id, jid, reason)
        if attempt >= most:
            self._settle(lambda: self.storage.finish_job(jid, attempt, "failed",
                                                         error=f"{reason}; gave up after {attempt} attempts"))
            return "failed"
        self._settle(lambda: self.storage.requeue_job(
            jid, attempt, f"{reason}; requeued after attempt {attempt} of {most}, resumes from its last checkpoint",
            count_attempt=True))
        return "requeued"

    def _settle(self, write) -> bool:
        """Record a job's outcome, retrying with backoff while the database refuses writes (JobLost propagates).
        Gives up only on shutdown: the job is then still `running`, and recovery requeues it."""
        delay = self.settings.poll_interval
        while True:
            try:
                write()
                return True
            except STORAGE_ERRORS as e:
                self.storage_failed = True
                if self.stopper.reason == "shutdown":
                    log.error("%s: cannot record a job's outcome (%s); leaving it to recovery", self.worker_id,
                              one_line(e))
                    return False
                log.warning("%s: cannot record a job's outcome (%s); retrying in %.1f s", self.worker_id,
                            one_line(e), delay)
                self._sleep(delay)
                delay = min(MAX_BACKOFF, delay * 2)

    def backoff(self, trouble: int) -> float:
        """Seconds to wait after `trouble` storage failures in a row: 2.5, 5, 10, 20, 30, 30, ... by default."""
        return min(MAX_BACKOFF, 5 * self.settings.poll_interval * 2 ** max(0, trouble - 1))

    def _sleep(self, seconds: float) -> None:
        """Sleep, waking early on shutdown (a cancel flag does not cut it short)."""
        end = time.monotonic() + seconds
        while self.stopper.reason != "shutdown" and (left := end - time.monotonic()) > 0:
            time.sleep(min(0.2, left))

    def serve(self) -> int:
        self.stopper.install_signal_handlers()
        signal.signal(signal.SIGUSR1, self._on_cancel_signal)
        threading.Thread(target=self._beat, name="heartbeat", daemon=True).start()
        pid = os.getpid()
        trouble = 0  # storage failures in a row: the backoff grows with them
        while self.stopper.reason != "shutdown":
            try:
                job = self.storage.claim_job(self.worker_id, pid)
            except Exception as e:
                trouble += 1
                log.error("%s: cannot claim jobs: %s; retrying in %.1f s", self.worker_id, one_line(e),
                          self.backoff(trouble))
                self._sleep(self.backoff(trouble))
                continue
            if job is None:
                self.stopper.event.wait(self.settings.poll_interval)
                continue
            with self._lock:
                self.job = job
            try:
                outcome = self.run_one(job)
            finally:
                with self._lock:
                    self.job = None
                self.stopper.clear_cancel()
            log.info("%s: job %s %s", self.worker_id, job["id"], outcome)
            trouble = trouble + 1 if self.storage_failed else 0
            if trouble:
                self._sleep(self.backoff(trouble))
        return 0


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="htlab-worker")
    p.add_argument("--settings", required=True)
    p.add_argument("--worker-id", required=True)
    p.add_argument("--parent", type=int)
    p.add_argument("--threads", type=int, default=1)
    args = p.parse_args(argv)
    set_parent_death_signal()
    if args.parent and os.getppid() != args.parent:
        return 0  # the server died before we started
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s %(levelname)s %(message)s")
    import torch

    torch.set_num_threads(max(1, args.threads))
    return Worker(Settings.from_json(args.settings), args.worker_id, args.parent).serve()


if __name__ == "__main__":
    sys.exit(main())
