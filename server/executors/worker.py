"""A local worker process: `python -m server.executors.worker --settings JSON --worker-id ID --parent PID`.

It runs `Settings.worker_nice` (10) steps nicer than the server, so the API answers first.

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
import faulthandler
import logging
import os
import signal
import sys
import threading
import time

from storage import JobLost, Storage

from ..jobs import StorageContext, execute
from ..jobs.context import Stopper
from ..settings import Settings
from ..versioning import code_version
from .outcome import Backoff, one_line, run_job

log = logging.getLogger("htlab.worker")
INTERRUPTED = "worker stopped (server shutdown); resumes from its last checkpoint"


def set_parent_death_signal(sig: int = signal.SIGTERM) -> None:
    if not sys.platform.startswith("linux"):
        return
    with contextlib.suppress(OSError, AttributeError):
        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, int(sig), 0, 0, 0)  # PR_SET_PDEATHSIG


class Worker:
    def __init__(self, settings: Settings, worker_id: str, parent: int | None):
        self.settings, self.worker_id, self.parent = settings, worker_id, parent
        self.stopper = Stopper()
        self.storage = Storage.open(settings.db_path)
        self.job: dict | None = None
        self.cancel_for: int | None = None
        self._lock = threading.Lock()
        # sleeps through self._sleep, looked up on each call (tests count the waits)
        self.retry = Backoff(settings.poll_interval, lambda: self.stopper.reason == "shutdown", worker_id,
                             sleep=lambda s: self._sleep(s))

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
        """Run a claimed job and record its outcome (server/executors/outcome.py decides which)."""
        ctx = StorageContext(self.storage, job, self.settings, self.stopper, code_version())
        log.info("%s: job %s (%s) attempt %s", self.worker_id, job["id"], job["kind"], job["attempts"])
        return run_job(self.storage, job, lambda: execute(ctx), self.retry, interrupted_note=INTERRUPTED,
                       max_attempts=self.settings.max_attempts)

    @property
    def storage_failed(self) -> bool:
        """The last job stopped (or its outcome waited) because the database refused a write."""
        return self.retry.failed

    def backoff(self, trouble: int) -> float:
        """Seconds to wait after `trouble` storage failures in a row: 2.5, 5, 10, 20, 30, 30, ... by default."""
        return self.retry.delay(trouble)

    def _sleep(self, seconds: float) -> None:
        self.retry.wait(seconds)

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
    faulthandler.register(signal.SIGUSR2, all_threads=True)  # `kill -USR2 <pid>`: every thread's stack, to stderr
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s %(levelname)s %(message)s")
    settings = Settings.from_json(args.settings)
    lower_priority(settings.worker_nice)
    import torch

    torch.set_num_threads(max(1, args.threads))
    return Worker(settings, args.worker_id, args.parent).serve()


def lower_priority(nice: int) -> None:
    """Run `nice` steps below the process that started us (the server), never above it: the API's
    requests are answered before the workers' rounds (issue 23). Only ever lowers: no privilege needed."""
    if nice > 0:
        with contextlib.suppress(OSError, AttributeError):
            os.nice(nice)


if __name__ == "__main__":
    sys.exit(main())
