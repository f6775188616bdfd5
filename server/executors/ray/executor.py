"""`RayExecutor`: a dispatcher thread claims queued jobs, up to `--workers` at once, and gives each to a
`JobDriver` thread. Like a local worker, a slot whose job met a database that refuses writes (or that
cannot claim) waits 2.5, 5, 10, 20, 30 s ... before it claims again."""

from __future__ import annotations

import contextlib
import logging
import os
import threading
import time

import ray

from storage import Storage

from ...settings import Settings
from ..base import Executor
from ..outcome import Backoff, one_line
from .cluster import connect, runs_per_task_option
from .driver import JobDriver
from .mailbox import epoch_of, new_mailbox

log = logging.getLogger("htlab.executor.ray")


class RayExecutor(Executor):
    name = "ray"

    def __init__(self, storage: Storage, settings: Settings, address: str | None = None,
                 runs_per_task: int | None = None, task_retries: int | None = None, workers: int | None = None,
                 tick: float = 0.2):
        super().__init__(storage, settings)
        self.address = address or None
        self.runs_per_task = runs_per_task_option(runs_per_task)
        self.task_retries = max(0, settings.max_attempts - 1 if task_retries is None else int(task_retries))
        self.n = max(1, int(workers if workers is not None else settings.workers))
        self.tick = tick
        prefix = f"ray:{self.host}:{os.getpid()}"
        self.slots = [f"{prefix}:{i}" for i in range(self.n)]
        self.drivers: dict[str, tuple[JobDriver, threading.Thread] | None] = dict.fromkeys(self.slots)
        self.history: dict[int, list[dict]] = {}  # job id -> its tasks, once its driver ended (newest 100)
        self.stopping = threading.Event()
        self.backoff = Backoff(settings.poll_interval, self.stopping.is_set, "ray dispatcher")
        self._thread: threading.Thread | None = None
        self._lock = threading.Lock()
        self._started = False
        self.mailbox = None
        self.mailbox_epoch = ""  # the instance that answered at start (a restart gives another)
        self._owns_ray = connect(self.address)  # here, so a bad address is a one-line error of `htlab serve`

    # ------------------------------------------------------------------ lifecycle
    def start(self) -> None:
        if self._started:
            return
        self._started = True
        self.recover_orphans()
        self.mailbox = new_mailbox()
        self.mailbox_epoch = epoch_of(self.mailbox)
        res = ray.cluster_resources()
        log.info("ray: %s, %s CPUs; %s run(s) per task", self.address or "local instance",
                 res.get("CPU", 0), self.runs_per_task or "auto")
        self._thread = threading.Thread(target=self._dispatch, name="htlab-ray-dispatch", daemon=True)
        self._thread.start()

    def stop(self, timeout: float | None = None) -> None:
        """Tell every task to checkpoint and return, requeue the jobs, then release Ray. Idempotent."""
        if self.stopping.is_set():
            return
        self.stopping.set()
        deadline = time.monotonic() + (timeout if timeout is not None else self.settings.kill_grace * 2 + 15)
        if self._thread is not None:
            self._thread.join(max(0.1, deadline - time.monotonic()))
        for held in self.drivers.values():
            if held is not None:
                held[1].join(max(0.1, deadline - time.monotonic()))
        for job in self.storage.running_jobs():
            if job["worker"] in self.drivers:
                # A driver that did not finish in time: requeued with the attempt counted, so the next claim
                # gets a new attempt number and the stuck driver's late writes are fenced out.
                log.warning("ray: job %s did not stop in time; requeued", job["id"])
                self.storage.recover_job(job["id"], "server stopped (ray executor) while the job was still "
                                         "stopping", attempt=job["attempts"])
        if self.mailbox is not None:
            with contextlib.suppress(Exception):
                ray.kill(self.mailbox)  # for good: no restart
        if self._owns_ray:
            with contextlib.suppress(Exception):
                ray.shutdown()
            self._owns_ray = False

    def info(self) -> dict:
        workers = []
        for slot, held in self.drivers.items():
            job = held[0].jid if held is not None and held[1].is_alive() else None
            workers.append({"id": slot, "pid": os.getpid(), "alive": not self.stopping.is_set(), "job": job})
        out = {"executor": self.name, "address": self.address or "local", "runs_per_task": self.runs_per_task or "auto",
               "workers": workers}
        with contextlib.suppress(Exception):
            res = ray.cluster_resources()
            out["cluster"] = {"nodes": sum(1 for n in ray.nodes() if n.get("Alive")), "cpus": res.get("CPU", 0)}
        return out

    def tasks(self, job_id: int) -> list[dict]:
        """The Ray tasks of a job: live, or as they ended (tests and debugging)."""
        with self._lock:
            for held in self.drivers.values():
                if held is not None and held[0].jid == job_id:
                    return [s.public() for s in held[0].shares]
            return list(self.history.get(job_id, []))

    # ------------------------------------------------------------------ dispatcher
    def _dispatch(self) -> None:
        last_scan = time.monotonic()
        trouble, next_claim = 0, 0.0  # storage failures in a row; no claim before next_claim
        while not self.stopping.wait(self.tick):
            try:
                for slot in self.slots:
                    held = self.drivers[slot]
                    if held is not None and not held[1].is_alive():
                        with self._lock:
                            self.history[held[0].jid] = [s.public() for s in held[0].shares]
                            while len(self.history) > 100:
                                self.history.pop(next(iter(self.history)))
                            self.drivers[slot] = None
                        trouble = trouble + 1 if held[0].retry.failed else 0
                        if trouble:
                            next_claim = time.monotonic() + self.backoff.delay(trouble)
                        held = None
                    if held is None and not self.stopping.is_set() and time.monotonic() >= next_claim:
                        self._claim(slot)
                if time.monotonic() - last_scan > 5:
                    self.recover_orphans()  # jobs of an earlier server or another executor whose worker died
                    last_scan = time.monotonic()
            except Exception as e:  # the database refuses: back off as a local worker does
                trouble += 1
                next_claim = time.monotonic() + self.backoff.delay(trouble)
                log.error("ray dispatcher: %s; retrying in %.1f s", one_line(e), self.backoff.delay(trouble))

    def _claim(self, slot: str) -> None:
        job = self.storage.claim_job(slot, os.getpid())
        if job is None:
            return
        driver = JobDriver(self, job, slot)
        t = threading.Thread(target=self._drive, args=(driver,), daemon=True, name=f"htlab-ray-job{job['id']}")
        with self._lock:
            self.drivers[slot] = (driver, t)
        t.start()

    @staticmethod
    def _drive(driver: JobDriver) -> None:
        outcome = driver.run()
        log.info("ray: job %s %s", driver.jid, outcome)
