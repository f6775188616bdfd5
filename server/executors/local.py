"""The `local` executor: N worker processes on this machine, supervised by a thread of the server.

Workers are `python -m server.executors.worker` subprocesses in their own
session (Ctrl-C reaches only the server, which then stops them in order), at
a lower priority than the server (`Settings.worker_nice`). A study, sweep or
search job's pieces run on every idle worker (server/executors/farm.py).
The supervisor thread respawns workers that die and recovers their work (the
job a worker coordinated; the piece it ran, alone), escalates cancels a worker
does not honour within `cancel_grace` (SIGTERM, then SIGKILL after
`kill_grace`), recovers jobs and pieces whose heartbeat went stale, and on
`stop()` shuts every worker down (SIGTERM: checkpoint and requeue; SIGKILL
after `kill_grace`).
"""

from __future__ import annotations

import contextlib
import dataclasses
import logging
import os
import signal
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field

from storage import Storage

from ..settings import Settings
from .base import Executor, pid_alive, worker_host

log = logging.getLogger("htlab.executor.local")


@dataclass
class Slot:
    index: int
    worker_id: str
    proc: subprocess.Popen | None = None
    started: float = 0.0
    failures: int = 0  # quick deaths in a row, for the respawn backoff
    next_spawn: float = 0.0
    term_sent: dict[tuple, float] = field(default_factory=dict)  # ("job"|"piece", id) -> when SIGTERM was sent


class LocalExecutor(Executor):
    name = "local"

    def __init__(self, storage: Storage, settings: Settings, workers: int | None = None,
                 env: dict[str, str] | None = None, tick: float = 0.25):
        super().__init__(storage, settings)
        self.n = max(1, int(workers if workers is not None else settings.workers))
        self.env = env
        self.tick = tick
        prefix = f"local:{self.host}:{os.getpid()}"
        self.slots = [Slot(i, f"{prefix}:{i}") for i in range(self.n)]
        self._stop = threading.Event()
        self._ready = threading.Event()
        self._thread: threading.Thread | None = None
        self._started = False

    # ------------------------------------------------------------------ lifecycle
    def start(self) -> None:
        if self._started:
            return
        self._started = True
        self.recover_orphans()
        # Workers are spawned by the supervisor thread: their parent-death signal is tied to it.
        self._thread = threading.Thread(target=self._supervise, name="htlab-supervisor", daemon=True)
        self._thread.start()
        self._ready.wait(30)

    def stop(self, timeout: float | None = None) -> None:
        if not self._started or self._stop.is_set():
            return
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout if timeout is not None else self.settings.kill_grace + 15)

    def info(self) -> dict:
        return {"executor": self.name, "workers": [
            {"id": s.worker_id, "pid": s.proc.pid if s.proc else None,
             "alive": bool(s.proc and s.proc.poll() is None)} for s in self.slots]}

    def worker_pids(self) -> list[int]:
        return [s.proc.pid for s in self.slots if s.proc and s.proc.poll() is None]

    # ------------------------------------------------------------------ supervisor
    def _spawn(self, slot: Slot) -> None:
        # One torch thread per worker: the networks are tiny, and intra-op threads only fight over the cores
        # (ten times slower on a busy 2-core machine). Parallelism comes from the workers.
        threads = 1
        # the worker count the workers see is this executor's: a coordinator cuts its job's pieces for it
        settings = dataclasses.replace(self.settings, workers=self.n)
        cmd = [sys.executable, "-m", "server.executors.worker", "--settings", settings.to_json(),
               "--worker-id", slot.worker_id, "--parent", str(os.getpid()), "--threads", str(threads)]
        env = dict(os.environ if self.env is None else self.env)
        root = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
        env["PYTHONPATH"] = os.pathsep.join(p for p in (root, env.get("PYTHONPATH")) if p)
        slot.proc = subprocess.Popen(cmd, env=env, start_new_session=True, stdin=subprocess.DEVNULL)
        slot.started = time.monotonic()
        slot.term_sent.clear()
        log.info("started worker %s (pid %s)", slot.worker_id, slot.proc.pid)

    def _supervise(self) -> None:
        try:
            for s in self.slots:
                self._spawn(s)
        finally:
            self._ready.set()
        last_scan = 0.0
        said: dict[str, float] = {}  # message -> when it was logged: a full disk must not fill it with logs
        while not self._stop.wait(self.tick):
            try:
                self._check_workers()
                if time.monotonic() - last_scan >= 1.0:
                    self._scan_jobs()
                    last_scan = time.monotonic()
            except Exception as e:  # keep supervising through transient database errors
                msg = f"supervisor: {type(e).__name__}: {e}"
                if time.monotonic() - said.get(msg, -1e9) >= 60:
                    log.error("%s (repeats are logged once a minute)", msg)
                    said[msg] = time.monotonic()
        self._shutdown_workers()

    def _check_workers(self) -> None:
        for s in self.slots:
            if s.proc is not None and s.proc.poll() is not None:
                rc = s.proc.returncode
                self._recover_slot(s, f"worker {s.worker_id} (pid {s.proc.pid}) exited with code {rc}")
                quick = time.monotonic() - s.started < 10
                s.failures = s.failures + 1 if quick else 0
                s.next_spawn = time.monotonic() + (min(30.0, 0.5 * 2 ** s.failures) if s.failures else 0.0)
                s.proc = None
            if s.proc is None and time.monotonic() >= s.next_spawn:
                self._spawn(s)

    def _recover_slot(self, s: Slot, reason: str, count_attempt: bool = True) -> None:
        """The slot's worker is gone: the job it coordinated is recovered (requeued, or failed after its last
        attempt), the piece it ran goes back to the queue alone (farm.py), for another worker."""
        for job in self.storage.running_jobs():
            if job["worker"] == s.worker_id:
                action = self.storage.recover_job(job["id"], reason, attempt=job["attempts"],
                                                  count_attempt=count_attempt)
                log.warning("job %s: %s -> %s", job["id"], reason, action)
        for pid, action in self.storage.recover_pieces(reason, worker=s.worker_id, count_try=count_attempt):
            log.warning("piece %s: %s -> %s", pid, reason, action)

    def _scan_jobs(self) -> None:
        now = time.time()
        ours = {s.worker_id: s for s in self.slots}
        for job in self.storage.running_jobs():
            slot = ours.get(job["worker"])
            if slot is not None:
                if slot.proc is None or slot.proc.poll() is not None:
                    continue  # _check_workers handles it
                if job["cancel_requested"] is not None:
                    self._escalate_cancel(slot, job, now)
                    continue
                if job["heartbeat"] is not None and now - job["heartbeat"] > self.settings.stale_after:
                    log.warning("job %s: worker %s is hung (no heartbeat); killing it", job["id"], slot.worker_id)
                    self._kill(slot.proc, signal.SIGKILL)
                continue
            # A job held by a worker we did not start (an earlier server's, or another executor's).
            stale = job["heartbeat"] is None or now - job["heartbeat"] > self.settings.stale_after
            if worker_host(job["worker"]) == self.host and not pid_alive(job["pid"]):
                reason = f"worker pid {job['pid']} is gone"
            elif stale:
                reason = f"worker {job['worker']} stopped sending heartbeats"
            else:
                continue
            action = self.storage.recover_job(job["id"], reason, attempt=job["attempts"])
            log.warning("job %s: %s -> %s", job["id"], reason, action)
        self._scan_pieces(ours, now)

    def _scan_pieces(self, ours: dict[str, Slot], now: float) -> None:
        """Pieces as jobs above: one that should stop (its job cancelled, ended or requeued) and does not
        is escalated on its worker, a hung one's worker killed, one of a dead worker we did not start
        requeued."""
        for p in self.storage.running_pieces():
            slot = ours.get(p["worker"])
            if slot is not None:
                if slot.proc is None or slot.proc.poll() is not None:
                    continue  # _check_workers handles it
                if p["cancel_requested"] is not None or p["stop_requested"] is not None \
                        or p["job_status"] != "running" or p["job_attempt"] != p["attempt"]:
                    since = min(t for t in (p["cancel_requested"], p["stop_requested"], p["updated_at"]) if t)
                    self._escalate(slot, ("piece", p["id"]), f"piece {p['idx'] + 1} of job {p['job_id']}",
                                   since, now)
                elif p["heartbeat"] is not None and now - p["heartbeat"] > self.settings.stale_after:
                    log.warning("piece %s of job %s: worker %s is hung (no heartbeat); killing it", p["idx"] + 1,
                                p["job_id"], slot.worker_id)
                    self._kill(slot.proc, signal.SIGKILL)
                continue
            stale = p["heartbeat"] is None or now - p["heartbeat"] > self.settings.stale_after
            if worker_host(p["worker"]) == self.host and not pid_alive(p["pid"]):
                reason = f"worker pid {p['pid']} is gone"
            elif stale:
                reason = f"worker {p['worker']} stopped sending heartbeats"
            else:
                continue
            for pid, action in self.storage.recover_pieces(reason, piece_id=p["id"]):
                log.warning("piece %s: %s -> %s", pid, reason, action)

    def _escalate_cancel(self, slot: Slot, job: dict, now: float) -> None:
        self._escalate(slot, ("job", job["id"]), f"job {job['id']}", job["cancel_requested"], now)

    def _escalate(self, slot: Slot, key: tuple[str, int], what: str, since: float, now: float) -> None:
        """A worker told to stop (a cancel) that has not within cancel_grace: SIGTERM, then SIGKILL."""
        waited = now - since
        sent = slot.term_sent.get(key)
        if sent is None and waited > self.settings.cancel_grace:
            log.warning("%s: worker did not honour cancel within %.0f s; SIGTERM", what, waited)
            self._kill(slot.proc, signal.SIGTERM)
            slot.term_sent[key] = now
        elif sent is not None and now - sent > self.settings.kill_grace:
            log.warning("%s: worker ignored SIGTERM; SIGKILL", what)
            self._kill(slot.proc, signal.SIGKILL)

    @staticmethod
    def _kill(proc: subprocess.Popen | None, sig: int) -> None:
        if proc is not None and proc.poll() is None:
            with contextlib.suppress(ProcessLookupError):
                os.kill(proc.pid, sig)

    def _shutdown_workers(self) -> None:
        live = [s for s in self.slots if s.proc is not None and s.proc.poll() is None]
        for s in live:
            self._kill(s.proc, signal.SIGTERM)
        deadline = time.monotonic() + self.settings.kill_grace + 5
        for s in live:
            try:
                s.proc.wait(max(0.1, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                log.warning("worker %s did not stop; SIGKILL", s.worker_id)
                self._kill(s.proc, signal.SIGKILL)
                with contextlib.suppress(subprocess.TimeoutExpired):
                    s.proc.wait(5)
        for s in self.slots:
            self._recover_slot(s, "server stopped", count_attempt=False)
            s.proc = None
