"""The executor interface: the job queue, storage and API are the same for every
executor; only where the work runs changes.

An executor is started by `htlab serve` (or a test) beside the web app and:
  * on `start()`, recovers jobs a dead worker left `running` (requeued to resume
    from their last checkpoint, or failed after `max_attempts`), then takes
    queued jobs from storage (`Storage.claim_job`) and runs them through
    `server.jobs.execute` with a `JobContext`;
  * keeps every running job's heartbeat fresh and its pid recorded, honours
    cancel requests (`jobs.cancel_requested`) within seconds, and recovers the
    jobs of workers that die while it runs;
  * on `stop()`, stops everything it started; interrupted jobs go back to the queue.

Job code never knows which executor runs it: the local executor's workers use
`StorageContext` (direct SQLite writes); a remote executor gives the job code a
context that forwards each call to the server process, which stays the only
SQLite writer. `worker` strings are `<executor>:<host>:<server pid>:<slot>`.
"""

from __future__ import annotations

import logging
import os
import socket
import time
from abc import ABC, abstractmethod

from storage import Storage

from ..settings import Settings

log = logging.getLogger("htlab.executor")


def pid_alive(pid: int | None) -> bool:
    """Whether a process runs with this pid (a zombie, dead but not yet reaped, does not count)."""
    if not pid:
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()[0] not in ("Z", "X")
    except (OSError, IndexError):
        return True


def worker_host(worker: str | None) -> str | None:
    parts = (worker or "").split(":")
    return parts[1] if len(parts) >= 2 else None


class Executor(ABC):
    name: str = "?"

    def __init__(self, storage: Storage, settings: Settings):
        self.storage, self.settings = storage, settings
        self.host = socket.gethostname()

    @abstractmethod
    def start(self) -> None:
        """Recover orphaned jobs, then begin running queued jobs (returns at once)."""

    @abstractmethod
    def stop(self, timeout: float | None = None) -> None:
        """Stop all work this executor started; held jobs are requeued. Idempotent."""

    def info(self) -> dict:
        return {"executor": self.name}

    def recover_orphans(self) -> list[tuple[int, str]]:
        """Jobs left `running` whose worker is dead: pid gone (same host) or heartbeat stale (any host)."""
        out = []
        now = time.time()
        for job in self.storage.running_jobs():
            stale = job["heartbeat"] is None or now - job["heartbeat"] > self.settings.stale_after
            same_host = worker_host(job["worker"]) == self.host
            if same_host and not pid_alive(job["pid"]):
                reason = f"worker pid {job['pid']} is gone"
            elif stale:
                age = "never" if job["heartbeat"] is None else f"{now - job['heartbeat']:.0f} s ago"
                reason = f"worker {job['worker']} stopped sending heartbeats (last {age})"
            else:
                continue
            action = self.storage.recover_job(job["id"], reason, attempt=job["attempts"])
            if action:
                log.warning("job %s: %s -> %s", job["id"], reason, action)
                out.append((job["id"], action))
        for p in self.storage.running_pieces():  # pieces of jobs still running elsewhere (server/executors/farm.py)
            if worker_host(p["worker"]) == self.host and not pid_alive(p["pid"]):
                reason = f"worker pid {p['pid']} is gone"
            elif p["heartbeat"] is None or now - p["heartbeat"] > self.settings.stale_after:
                reason = f"worker {p['worker']} stopped sending heartbeats"
            else:
                continue
            for pid, action in self.storage.recover_pieces(reason, piece_id=p["id"]):
                log.warning("piece %s: %s -> %s", pid, reason, action)
        return out
