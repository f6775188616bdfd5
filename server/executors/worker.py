"""A local worker process: `python -m server.executors.worker --settings JSON --worker-id ID --parent PID`.

It runs `Settings.worker_nice` (10) steps nicer than the server, so the API answers first.

Takes work from SQLite one item at a time (`Storage.claim_work`): a queued job, which it then coordinates,
or a piece of another worker's study, sweep or search job (server/executors/farm.py: the running job with
the fewest workers on it first). A job it coordinates runs its own pieces here first, while idle workers
take the others. A heartbeat thread keeps the job's and the piece's heartbeats fresh and watches for
cancel requests and for the parent's death (also PR_SET_PDEATHSIG on Linux), so no worker outlives its
server. SIGTERM means "shut down": training stops at the next round boundary, checkpoints, and the job (or
the piece) goes back to the queue; SIGUSR1 means "your job was cancelled", or "your piece should stop"
(sent by the heartbeat thread to interrupt long evaluations); SIGUSR2 dumps every thread's stack.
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
from ..jobs.context import Stop, Stopper
from ..jobs.execute import FARMED, execute_piece
from ..jobs.piece_context import PieceContext
from ..settings import Settings
from ..versioning import code_version
from .farm import Farm
from .outcome import STORAGE_ERRORS, Backoff, one_line, run_job, run_piece, storage_trouble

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
        self.job: dict | None = None  # the job this worker coordinates
        self.piece: dict | None = None  # the piece it runs (of that job, or of another worker's)
        self.coordinating = False  # the piece is of its own job: it stops with the job, never on its own
        self.cancel_for: tuple[str, int] | None = None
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
                job, piece, own = self.job, self.piece, self.coordinating
            try:
                if job is not None and self.storage.heartbeat(job["id"], job["attempts"]):
                    self._cancel(("job", job["id"]))
                if piece is not None and self.storage.piece_heartbeat(piece["id"], self.worker_id) and not own:
                    self._cancel(("piece", piece["id"]))  # its job is being cancelled, ended, or requeued
            except JobLost:
                pass
            except Exception as e:  # a transient database error must not kill the heartbeat
                log.warning("%s: heartbeat failed: %s", self.worker_id, one_line(e))
            time.sleep(self.settings.heartbeat_every)

    def _cancel(self, what: tuple[str, int]) -> None:
        if self.stopper.reason is None:
            self.cancel_for = what
            os.kill(os.getpid(), signal.SIGUSR1)  # interrupt the main thread promptly

    def _on_cancel_signal(self, *_) -> None:
        job, piece = self.job, self.piece
        if (job is not None and self.cancel_for == ("job", job["id"])) or \
                (piece is not None and self.cancel_for == ("piece", piece["id"])):
            self.stopper.request("cancel")

    def _holding(self, piece: dict | None, own: bool = False) -> None:
        with self._lock:
            self.piece, self.coordinating = piece, own

    # -- a job
    def run_one(self, job: dict) -> str:
        """Run a claimed job and record its outcome (server/executors/outcome.py decides which). A study,
        sweep or search job is coordinated here and its pieces run on every idle worker (farm.py)."""
        ctx = StorageContext(self.storage, job, self.settings, self.stopper, code_version())
        log.info("%s: job %s (%s) attempt %s", self.worker_id, job["id"], job["kind"], job["attempts"])
        if job["kind"] in FARMED:
            farm = Farm(self, ctx)
            body = lambda: {**execute(ctx, units=farm.units, potentials=farm.potentials),  # noqa: E731
                            "local": farm.summary()}
        else:
            body = lambda: execute(ctx)  # noqa: E731
        return run_job(self.storage, job, body, self.retry, interrupted_note=INTERRUPTED,
                       max_attempts=self.settings.max_attempts)

    def run_own_piece(self, piece: dict, job: dict, on_write) -> None:
        """A piece of the job this worker coordinates, here and now. A stop, a lost job or a refused write
        ends the job (its outcome decides); any other error fails the piece and, raised again, the job."""
        ctx = PieceContext(self.storage, job, piece, self.worker_id, self.settings, self.stopper, code_version(),
                           on_write)
        self._holding(piece, own=True)
        try:
            try:
                result = execute_piece(ctx)
            except (Stop, JobLost):
                raise
            except Exception as e:
                if not storage_trouble(e):
                    with contextlib.suppress(JobLost, *STORAGE_ERRORS):
                        self.storage.finish_piece(piece["id"], self.worker_id, "failed", error=one_line(e))
                raise
            self.storage.finish_piece(piece["id"], self.worker_id, "done", result=result)
        finally:
            self._holding(None)

    # -- a piece of another worker's job
    def run_piece(self, piece: dict, job: dict) -> str:
        ctx = PieceContext(self.storage, job, piece, self.worker_id, self.settings, self.stopper, code_version())
        log.info("%s: piece %s of job %s (%s), try %s", self.worker_id, piece["idx"] + 1, job["id"], job["kind"],
                 piece["tries"] + 1)
        self._holding(piece)
        try:
            return run_piece(self.storage, piece, self.worker_id, lambda: execute_piece(ctx), self.retry)
        finally:
            self._holding(None)
            self.stopper.clear_cancel()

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
                work = self.storage.claim_work(self.worker_id, pid)
            except Exception as e:
                trouble += 1
                log.error("%s: cannot claim work: %s; retrying in %.1f s", self.worker_id, one_line(e),
                          self.backoff(trouble))
                self._sleep(self.backoff(trouble))
                continue
            if work is None:
                self.stopper.wait(self.settings.poll_interval)
                continue
            what, item, job = work
            if what == "piece":
                outcome = self.run_piece(item, job)
                log.info("%s: piece %s of job %s %s", self.worker_id, item["idx"] + 1, job["id"], outcome)
            else:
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
