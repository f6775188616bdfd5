"""The `ray` executor: the same job queue, storage and API as `local`; the work runs as Ray tasks.

    htlab serve --executor ray [--ray-address ADDRESS] [--workers N]

How it works (docs/scaling.md has the operator's view):

* The server process is the Ray driver. With an address it connects to that cluster (`auto`, `HOST:6379`,
  `ray://HOST:10001`); without one it starts a local instance sized for a small machine (2 CPUs, no
  dashboard, a 200 MB object store). Ray's token authentication stays on.
* A dispatcher thread claims queued jobs from SQLite, up to `--workers` at once, and hands each to a
  `JobDriver` thread. The driver splits the job into *shares*, one Ray task each: a train or study job's
  units are cut into shares of `runs_per_task` runs, stacked in one Trainer per task. The default, auto,
  gives one task per team x seed when the cluster has a CPU for every two of them, and otherwise stacks
  just enough runs per task (up to 8) for about two tasks per CPU: a stacked run costs much less than a
  task of its own (3x on a 2-core machine, docs/scaling.md). `HTLAB_RAY_RUNS_PER_TASK=N` fixes it.
  An evaluate job is one task. Runs are stacking-invariant (randomness is counter-based and keyed by each
  run's seed), so every split gives the curves and evaluations the local executor gives.
* A task runs the local workers' job code (`server.jobs.units`: train_unit, evaluate_group, or
  `run_evaluate`) through a `TaskContext`: each write (runs started, a round's curve points and progress,
  a checkpoint, runs finished, an evaluation) becomes a message posted, in order, to a `Mailbox` actor on
  the server's node. The driver drains the mailbox every `tick` and applies the messages to SQLite, so the
  server stays the only writer of the database and of its checkpoint directory.
* Checkpoints: a task on another node cannot write the server's disk. It checkpoints into a temporary
  directory of its own node, and ships the files (state.pt + config.json, as bytes) in its checkpoint
  message; the driver writes them atomically to `<db>.d/runs/<id>/`, where a local executor would have
  put them. A retried or resumed task gets the server's latest files back as task arguments.
* Cancel: every post returns the job's stop flag, so a task stops at its next round (cooperatively).
  Tasks not started yet are cancelled at once with `ray.cancel`; a running task that has not stopped
  within `cancel_grace` gets `ray.cancel` (KeyboardInterrupt in the task), then `ray.cancel(force=True)`
  (its worker is killed) after `kill_grace` more.
* A task whose worker or node dies (WorkerCrashedError, NodeDiedError, OutOfMemoryError, ...) is
  resubmitted from its runs' last shipped checkpoint, up to `task_retries` times; the job's note says so
  and `result.ray.retries` lists it. The other tasks keep running. A task that raises (a bug, a bad
  checkpoint) fails the job with that one-line error, as a local worker would.
* `stop()`: the tasks are told to shut down (checkpoint, ship, return); the jobs go back to the queue
  without using an attempt; then the mailbox is killed and a Ray instance we started is shut down.

Imports `ray` at the top on purpose: without the extra, `create_executor("ray")` reports how to install it.
"""

from __future__ import annotations

import contextlib
import logging
import math
import os
import shutil
import socket
import tempfile
import threading
import time
import traceback
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import ray
from ray.util.scheduling_strategies import NodeAffinitySchedulingStrategy

from core import checkpoint
from storage import JobLost, Storage
from storage import jobs as job_rows

from ..jobs import Cancelled, Interrupted, run_evaluate, run_study, run_train
from ..jobs.context import JobContext, Stopper, StorageContext
from ..jobs.units import Progress, run_units
from ..settings import Settings
from ..versioning import code_version
from .base import Executor
from .worker import one_line

log = logging.getLogger("htlab.executor.ray")

RUNS_PER_TASK_ENV = "HTLAB_RAY_RUNS_PER_TASK"
MAX_STACK = 8  # auto never stacks more runs than this in one task
LOCAL_INSTANCE = {"num_cpus": 2, "include_dashboard": False, "object_store_memory": 200 * 1024**2}
CHECKPOINT_FILES = (checkpoint.STATE, checkpoint.CONFIG)  # written in this order, like core.checkpoint.save


# ---------------------------------------------------------------------------------------------- Ray plumbing
def connect(address: str | None = None) -> bool:
    """Connect this process to Ray. Returns whether it called `ray.init` (then it should shut Ray down)."""
    if ray.is_initialized():
        return False
    if address:
        reachable(address)
    try:
        if address:
            ray.init(address=address, namespace="htlab")
        else:
            ray.init(namespace="htlab", **LOCAL_INSTANCE)
    except Exception as e:
        where = f"the Ray cluster at {address}" if address else "a local Ray instance"
        raise RuntimeError(f"ray: cannot connect to {where}: {one_line(e)}") from None
    return True


def reachable(address: str, timeout: float = 5.0) -> None:
    """Fail in seconds, not minutes (ray.init retries a dead address for a long time): HOST:PORT and
    ray://HOST:PORT must accept a TCP connection. `auto` and other forms are left to Ray."""
    hostport = address.removeprefix("ray://")
    host, sep, port = hostport.rpartition(":")
    if not sep or not port.isdigit() or address == "auto":
        return
    try:
        socket.create_connection((host.strip("[]"), int(port)), timeout=timeout).close()
    except OSError as e:
        raise RuntimeError(f"ray: cannot reach the Ray cluster at {address}: {e.strerror or e}") from None


def runs_per_task_option(value: int | str | None = None) -> int | None:
    """How many runs a task stacks: an integer >= 1, or None for `auto` (the default; HTLAB_RAY_RUNS_PER_TASK)."""
    v = value if value is not None else (os.environ.get(RUNS_PER_TASK_ENV) or "auto")
    if v == "auto":
        return None
    try:
        n = int(v)
    except (TypeError, ValueError):
        n = 0
    if n < 1:
        raise ValueError(f"runs_per_task ({RUNS_PER_TASK_ENV}): must be an integer >= 1 or auto, got {v!r}")
    return n


def auto_runs_per_task(runs: int, cpus: float) -> int:
    """Enough tasks to keep every CPU of the cluster busy, with about two tasks per CPU to even out their
    lengths; beyond that, runs are stacked (up to MAX_STACK), which costs less per run than separate tasks.
    One run per task on a cluster with at least half as many CPUs as the unit has runs."""
    return max(1, min(MAX_STACK, math.ceil(runs / max(1.0, 2 * cpus))))


def cluster_cpus() -> float:
    try:
        return float(ray.cluster_resources().get("CPU", 1.0))
    except Exception:
        return 1.0


def _mailbox_class():
    class Mailbox:
        """A Ray actor on the driver's node: tasks post messages, drivers take them; drivers set stop flags,
        which every post returns. Keys: a job (attempt) `job_key`, and per task (try) `task_key`.
        Defined in a function so Ray ships it by value: the actor's worker starts without importing htlab."""

        def __init__(self) -> None:
            self.inbox: dict[str, list] = {}
            self.flags: dict[str, str] = {}
            self.closed: set[str] = set()

        def post(self, job_key: str, task_key: str, messages: list) -> str | None:
            if job_key in self.closed:
                return "cancel"  # the job is over: whatever still runs for it should stop
            self.inbox.setdefault(job_key, []).extend((task_key, m) for m in messages)
            return self.flags.get(job_key)

        def take(self, job_key: str) -> list:
            return self.inbox.pop(job_key, [])

        def flag(self, job_key: str, reason: str) -> None:
            if self.flags.get(job_key) != "cancel":  # cancel wins over shutdown
                self.flags[job_key] = reason

        def close(self, job_key: str) -> None:
            self.inbox.pop(job_key, None)
            self.flags.pop(job_key, None)
            self.closed.add(job_key)

    return Mailbox


Mailbox = _mailbox_class()
MailboxActor = ray.remote(num_cpus=0, max_restarts=0)(Mailbox)


def new_mailbox():
    """A mailbox actor, placed on this (the driver's) node when it is a node of the cluster."""
    try:
        here = ray.get_runtime_context().get_node_id()
        strategy = NodeAffinitySchedulingStrategy(node_id=here, soft=True)
        return MailboxActor.options(scheduling_strategy=strategy).remote()
    except Exception:  # Ray Client: no local node
        return MailboxActor.remote()


class Poster:
    """A task's side of the mailbox. Posts are fire-and-forget (Ray runs one caller's actor calls in order):
    a task that blocked in `ray.get` would lend its CPU to the next task, which makes Ray start extra worker
    processes on a small machine. The stop flag is read from the latest post that has completed, at no wait."""

    def __init__(self, mailbox, job_key: str, task_key: str):
        self.mailbox, self.job_key, self.task_key = mailbox, job_key, task_key
        self.last = None
        self.flag: str | None = None

    def post(self, kind: str, payload: Any = None) -> str | None:
        self.last = self.mailbox.post.remote(self.job_key, self.task_key, [(kind, payload)])
        self._read()
        return self.flag

    def _read(self) -> None:
        if self.last is not None and ray.wait([self.last], timeout=0)[0]:
            self.flag = ray.get(self.last) or self.flag

    def flush(self, timeout: float = 60.0) -> None:
        """Wait (polling, never blocking in Ray) until every post so far has reached the mailbox."""
        deadline = time.monotonic() + timeout
        while self.last is not None and not ray.wait([self.last], timeout=0)[0]:
            if time.monotonic() > deadline:
                raise TimeoutError("the server's mailbox does not answer")
            time.sleep(0.002)
        self._read()


def failure_kind(e: BaseException) -> str:
    """How a task ended badly: `cancelled` (ray.cancel), `error` (its code raised), `lost` (worker/node died)."""
    if isinstance(e, ray.exceptions.TaskCancelledError):
        return "cancelled"
    if isinstance(e, ray.exceptions.RayTaskError):
        return "error"
    return "lost"


def task_error(e: BaseException) -> BaseException:
    """The exception a task's code raised (RayTaskError wraps it)."""
    cause = getattr(e, "cause", None)
    return cause if isinstance(cause, BaseException) else e


# ---------------------------------------------------------------------------------------------- task side
class TaskContext(JobContext):
    """A share of a job inside a Ray task: reads come with the task's arguments, writes go to the mailbox.

    `spec`: job (id, kind, attempts, run_ids, plan with this share's units), job_key, task_key, runs (the run
    rows), checkpoints ({run_id: {file: bytes}}), evals_done ({run_id: eval_id}), checkpoint_every.
    """

    def __init__(self, spec: dict, mailbox, base: Path):
        self.spec, self.base = spec, base
        self.poster = Poster(mailbox, spec["job_key"], spec["task_key"])
        self.job = spec["job"]
        self.checkpoint_every = int(spec["checkpoint_every"])

    def post(self, kind: str, payload: Any = None) -> None:
        self.poster.post(kind, payload)

    # -- reads
    def run(self, run_id: int) -> dict:
        return self.spec["runs"][run_id]

    def run_dir(self, run_id: int) -> Path:
        return self.base / str(int(run_id))

    def evaluations_done(self) -> dict[int, int]:
        return dict(self.spec["evals_done"])

    def load_curve(self, run_id: int) -> list[dict]:
        raise NotImplementedError("a Ray task does not read curves; the server summarises")

    def load_trials(self, eval_id: int) -> dict[str, list[dict]]:
        raise NotImplementedError("a Ray task does not read trials; the server summarises")

    # -- writes, shipped to the server in order
    def start_runs(self, from_episode: dict[int, int]) -> None:
        self.post("start_runs", dict(from_episode))

    def progress(self, fraction, *, episodes_done=None, phase=None, curves=None, run_episodes=None) -> None:
        self.post("progress", {"episodes_done": episodes_done, "phase": phase, "curves": curves,
                               "run_episodes": run_episodes})
        self.check_stop()

    def checkpointed(self, run_ids: list[int], episode: int) -> None:
        files = {rid: {name: (self.run_dir(rid) / name).read_bytes() for name in CHECKPOINT_FILES}
                 for rid in run_ids}
        self.post("checkpoint", {"run_ids": list(run_ids), "episode": int(episode), "files": files})

    def finish_runs(self, summaries: dict[int, dict]) -> None:
        self.post("finish_runs", summaries)

    def save_evaluation(self, run_id, *, protocol, summary, trials, run_summary) -> int:
        self.post("evaluation", {"run_id": run_id, "protocol": protocol, "summary": summary, "trials": trials,
                                 "run_summary": run_summary})
        return -1  # the server assigns the id; the task never uses it

    def save_study(self, name, quick, results) -> None:
        raise NotImplementedError("the server saves studies")

    def set_result(self, result) -> None:
        raise NotImplementedError("the server sets job results")

    def check_stop(self) -> None:
        flag = self.poster.flag
        if flag == "cancel":
            raise Cancelled("cancelled")
        if flag == "shutdown":
            raise Interrupted("server shutting down")


def run_share(spec: dict, mailbox) -> dict:
    """The body of one Ray task: train (and evaluate) a share's units, or evaluate a run."""
    import torch

    torch.set_num_threads(1)  # tiny networks: parallelism comes from the tasks (as with local workers)
    base = Path(tempfile.mkdtemp(prefix="htlab-ray-task-"))
    ctx = TaskContext(spec, mailbox, base)
    try:
        ctx.post("hello", {"pid": os.getpid(), "host": socket.gethostname(), "code_version": code_version(),
                           "node": ray.get_runtime_context().get_node_id()})
        for rid, files in spec["checkpoints"].items():
            d = ctx.run_dir(rid)
            d.mkdir(parents=True, exist_ok=True)
            for name in CHECKPOINT_FILES:
                (d / name).write_bytes(files[name])
        ctx.check_stop()
        if spec["job"]["kind"] == "evaluate":
            run_evaluate.run(ctx)
        else:
            run_units(ctx)
        status = "done"
    except Cancelled:
        status = "cancelled"
    except Interrupted:
        status = "interrupted"
    finally:
        shutil.rmtree(base, ignore_errors=True)
    ctx.poster.flush()  # the server drains the mailbox once it sees the task done: everything must be there
    return {"status": status}


share_task = ray.remote(num_cpus=1, max_retries=0)(run_share)  # retries are the driver's: visible, resumed


# ---------------------------------------------------------------------------------------------- server side
class TaskFailed(RuntimeError):
    """A task's worker or node was lost more often than the executor retries."""


@dataclass
class Share:
    index: int
    run_ids: list[int]
    units: list[dict] | None  # None: the evaluate job's plan
    tries: int = 0
    key: str = ""
    ref: Any = None
    started: float | None = None
    pid: int | None = None
    host: str | None = None
    node: str | None = None
    version: str = ""
    episodes: int = 0  # the share's episodes done, as its last progress message said
    status: str = "pending"  # pending | running | done | cancelled | interrupted | failed | lost
    escalated: int = 0  # 1: ray.cancel sent, 2: ray.cancel(force=True) sent
    last_error: str = ""
    ended: str = ""  # how it ended: returned | flag (stopped by the flag) | ray.cancel | error | lost

    def public(self) -> dict:
        return {"index": self.index, "run_ids": self.run_ids, "status": self.status, "tries": self.tries + 1,
                "ended": self.ended, "pid": self.pid, "host": self.host, "node": self.node}


def set_note(storage: Storage, job_id: int, attempt: int, note: str) -> None:
    """The job's note (the API's `note`), fenced by attempt like every worker write. Storage has no method for
    a note outside a requeue, so this uses the storage package's own row functions (no SQL here)."""
    now = time.time()
    with storage.db.write() as c:
        job_rows.fence(c, job_id, attempt)
        job_rows.update(c, job_id, now, note=note)


class JobDriver:
    """Runs one claimed job: its shares as Ray tasks, their messages into SQLite, then the job's own epilogue
    (a study's summary) through the same job code a local worker runs."""

    def __init__(self, ex: RayExecutor, job: dict):
        self.ex, self.job = ex, job
        self.storage, self.settings = ex.storage, ex.settings
        self.jid, self.attempt = int(job["id"]), int(job["attempts"])
        self.job_key = f"{self.jid}:{self.attempt}"
        self.ctx = StorageContext(self.storage, job, self.settings, Stopper(), code_version())
        self.shares: list[Share] = []
        self.by_key: dict[str, Share] = {}
        self.runs: dict[int, dict] = {}
        self.progress: Progress | None = None
        self.eval_ids: dict[int, int] = {}
        self.stop_reason: str | None = None  # cancel | shutdown | abort
        self.stop_at = 0.0
        self.error: BaseException | None = None
        self.retries: list[dict] = []
        self.last_write = time.monotonic()

    # -- the job
    def run(self) -> str:
        jid, attempt, st = self.jid, self.attempt, self.storage
        log.info("ray: job %s (%s) attempt %s", jid, self.job["kind"], attempt)
        try:
            try:
                result = self._execute()
                st.finish_job(jid, attempt, "succeeded", result={**result, "ray": self.summary()})
                return "succeeded"
            except Cancelled:
                st.finish_job(jid, attempt, "cancelled")
                return "cancelled"
            except Interrupted:
                st.requeue_job(jid, attempt, "server stopped (ray executor); resumes from its last checkpoint",
                               count_attempt=False)
                return "requeued"
            except JobLost:
                raise
            except Exception as e:
                log.error("ray: job %s failed:\n%s", jid, traceback.format_exc())
                st.finish_job(jid, attempt, "failed", error=one_line(e))
                return "failed"
        except JobLost:
            log.warning("ray: job %s was taken away (cancelled or recovered)", jid)
            return "lost"
        finally:
            self._abort()

    def _execute(self) -> dict:
        kind = self.job["kind"]
        if kind == "study":
            return run_study.run(self.ctx, units=self.farm_units)
        if kind == "train":
            return run_train.run(self.ctx, units=self.farm_units)
        if kind == "evaluate":
            return self.farm_evaluate()
        raise ValueError(f"kind: unknown job kind {kind!r}")

    def farm_units(self, ctx: JobContext) -> dict[int, int]:
        """What `run_units` does, as one Ray task per share. Returns run_id -> eval_id of evaluated runs."""
        units = self.job["plan"]["units"]
        cpus = cluster_cpus()
        for u in units:
            n = self.ex.runs_per_task or auto_runs_per_task(len(u["runs"]), cpus)
            for i in range(0, len(u["runs"]), n):
                chunk = u["runs"][i:i + n]
                self.shares.append(Share(len(self.shares), chunk, [{"runs": chunk, "eval": u.get("eval")}]))
        self.runs = {rid: ctx.run(rid) for u in units for rid in u["runs"]}
        evaluated = [rid for u in units if u.get("eval") for rid in u["runs"]]
        self.eval_ids = {rid: eid for rid, eid in ctx.evaluations_done().items() if rid in evaluated}
        self.progress = Progress(ctx, sum(r["episodes_total"] for r in self.runs.values()), len(evaluated))
        self.progress.evals = len(self.eval_ids)
        self._loop()
        return {rid: self.eval_ids[rid] for rid in evaluated}

    def farm_evaluate(self) -> dict:
        rid = int(self.job["plan"]["run_id"])
        if not checkpoint.has_checkpoint(self.settings.run_dir(rid)):
            raise FileNotFoundError(f"run {rid} has no checkpoint to evaluate (deleted or never trained)")
        self.shares = [Share(0, [rid], None)]
        self.runs = {rid: self.ctx.run(rid)}
        self.progress = Progress(self.ctx, 0, 1)
        self._loop()
        return {"eval_id": self.eval_ids[rid]}

    def summary(self) -> dict:
        return {"tasks": len(self.shares), "runs_per_task": self.ex.runs_per_task or "auto",
                "task_runs": [len(s.run_ids) for s in self.shares], "retries": self.retries,
                "hosts": sorted({s.host for s in self.shares if s.host})}

    # -- tasks
    def _spec(self, s: Share) -> dict:
        checkpoints = {}
        for rid in s.run_ids:
            d = self.settings.run_dir(rid)
            if checkpoint.has_checkpoint(d):
                checkpoints[rid] = {name: (d / name).read_bytes() for name in CHECKPOINT_FILES}
        plan = self.job["plan"] if s.units is None else {"units": s.units,
                                                          "checkpoint_every": self.ctx.checkpoint_every}
        job = {"id": self.jid, "kind": self.job["kind"], "attempts": self.attempt, "run_ids": s.run_ids,
               "plan": plan}
        return {"job": job, "job_key": self.job_key, "task_key": s.key,
                "runs": {rid: self.runs[rid] for rid in s.run_ids}, "checkpoints": checkpoints,
                "evals_done": {rid: self.eval_ids[rid] for rid in s.run_ids if rid in self.eval_ids},
                "checkpoint_every": self.ctx.checkpoint_every}

    def _submit(self, s: Share) -> None:
        self.by_key.pop(s.key, None)
        s.key = f"{self.job_key}:{s.index}:{s.tries}"
        self.by_key[s.key] = s
        s.started, s.escalated, s.status = None, 0, "pending"
        name = f"htlab-job{self.jid}-task{s.index}"
        s.ref = share_task.options(name=name).remote(self._spec(s), self.ex.mailbox)

    def _live(self) -> list[Share]:
        return [s for s in self.shares if s.ref is not None]

    def _loop(self) -> None:
        for s in self.shares:
            self._submit(s)
        self._note_tasks()
        while live := self._live():
            refs = [s.ref for s in live]
            ready, _ = ray.wait(refs, num_returns=1, timeout=self.ex.tick)
            if ready:
                ready, _ = ray.wait(refs, num_returns=len(refs), timeout=0)
            self._drain()  # a finished task's last messages were posted before it returned
            by_ref = {s.ref: s for s in live}
            for ref in ready:
                self._settle(by_ref[ref])
            self._watch()
        self._drain()
        if self.error is not None:
            raise self.error
        if self.stop_reason == "cancel":
            raise Cancelled("cancelled")
        if self.stop_reason == "shutdown":
            raise Interrupted("server shutting down")
        failed = [s for s in self.shares if s.status == "lost"]
        if failed:
            raise TaskFailed("; ".join(self._lost_text(s) for s in failed))

    def _settle(self, s: Share) -> None:
        ref, s.ref = s.ref, None
        try:
            s.status = ray.get(ref)["status"]
            s.ended = "returned" if s.status == "done" else "flag"
            return
        except Exception as e:
            kind, err = failure_kind(e), e
        s.ended = "ray.cancel" if s.escalated else kind
        if self.stop_reason is not None:  # our own ray.cancel, or a casualty of the stop: the stop decides
            s.status = "cancelled" if self.stop_reason != "shutdown" else "interrupted"
            return
        if kind == "cancelled":  # someone else cancelled it (ray CLI): treat it like a lost task
            kind = "lost"
        if kind == "error":
            s.status = "failed"
            self.error = task_error(err)
            self._stop("abort")
            return
        s.last_error = self._short(err)
        if s.tries < self.ex.task_retries:
            where = self._resume_point(s)
            self.retries.append({"task": s.index, "run_ids": s.run_ids, "try": s.tries + 2, "host": s.host,
                                 "pid": s.pid, "error": self._short(err), "resumes_at": where})
            note = (f"ray task {s.index + 1}/{len(self.shares)} (run {', '.join(map(str, s.run_ids))}) lost"
                    f"{self._where(s)}: {self._short(err)}; retry {s.tries + 1} of {self.ex.task_retries} "
                    f"from {'its checkpoint at episode ' + str(where) if where else 'the start'}")
            log.warning("ray: job %s: %s", self.jid, note)
            set_note(self.storage, self.jid, self.attempt, note)
            s.tries += 1
            self._submit(s)
            return
        s.status = "lost"
        log.error("ray: job %s: %s", self.jid, self._lost_text(s))

    @staticmethod
    def _short(e: BaseException) -> str:
        return one_line(e)[:300]

    @staticmethod
    def _where(s: Share) -> str:
        return f" on {s.host} (worker pid {s.pid})" if s.host else ""

    def _lost_text(self, s: Share) -> str:
        return (f"ray task {s.index + 1}/{len(self.shares)} (run {', '.join(map(str, s.run_ids))}) lost"
                f"{self._where(s)} {s.tries + 1} times; last: {s.last_error}")

    def _resume_point(self, s: Share) -> int:
        eps = []
        for rid in s.run_ids:
            d = self.settings.run_dir(rid)
            if not checkpoint.has_checkpoint(d):
                return 0
            eps.append(int(checkpoint.read_config(d)[1].get("episodes_done") or 0))
        return min(eps) if eps else 0

    def _note_tasks(self) -> None:
        if len(self.shares) > 1:
            most = max(len(s.run_ids) for s in self.shares)
            set_note(self.storage, self.jid, self.attempt, f"running as {len(self.shares)} ray tasks (up to {most} "
                     f"run{'s' if most != 1 else ''} stacked per task)")

    # -- stop: cooperative flag, then ray.cancel, then ray.cancel(force=True)
    def _stop(self, reason: str) -> None:
        rank = {None: 0, "shutdown": 1, "cancel": 2, "abort": 3}
        if rank[reason] <= rank[self.stop_reason]:
            return
        first = self.stop_reason is None
        self.stop_reason = reason
        if first:
            self.stop_at = time.monotonic()
        ray.get(self.ex.mailbox.flag.remote(self.job_key, "shutdown" if reason == "shutdown" else "cancel"))
        for s in self._live():
            if s.started is None:  # not running yet: nothing to save, take it off the queue
                with contextlib.suppress(Exception):
                    ray.cancel(s.ref)
                s.escalated = 1

    def _watch(self) -> None:
        now = time.monotonic()
        if self.ex.stopping.is_set():
            self._stop("shutdown")
        if now - self.last_write >= self.settings.heartbeat_every:
            if self.storage.heartbeat(self.jid, self.attempt):
                self._stop("cancel")
            self.last_write = now
        if self.stop_reason is None:
            return
        waited = now - self.stop_at
        grace = self.settings.cancel_grace if self.stop_reason != "shutdown" else self.settings.kill_grace + 5
        for s in self._live():
            if s.escalated == 0 and waited > grace:
                log.warning("ray: job %s: task %s did not stop within %.0f s; ray.cancel", self.jid, s.index, waited)
                with contextlib.suppress(Exception):
                    ray.cancel(s.ref)
                s.escalated = 1
            elif s.escalated == 1 and waited > grace + self.settings.kill_grace:
                log.warning("ray: job %s: task %s ignored ray.cancel; force", self.jid, s.index)
                with contextlib.suppress(Exception):
                    ray.cancel(s.ref, force=True)
                s.escalated = 2

    def _abort(self) -> None:
        """Nothing keeps running for a job that ended (failed, lost, or a bug in this driver)."""
        for s in self.shares:
            if s.ref is not None:
                with contextlib.suppress(Exception):
                    ray.cancel(s.ref, force=True)
                s.ref = None
                s.status = "cancelled"
        with contextlib.suppress(Exception):
            self.ex.mailbox.close.remote(self.job_key)

    # -- messages into SQLite
    def _drain(self) -> None:
        for task_key, (kind, payload) in ray.get(self.ex.mailbox.take.remote(self.job_key)):
            s = self.by_key.get(task_key)
            if s is not None:  # else: a superseded try of a retried task
                self._apply(s, kind, payload)

    def _apply(self, s: Share, kind: str, p: Any) -> None:
        st, jid, attempt = self.storage, self.jid, self.attempt
        if kind == "hello":
            s.started, s.status = time.monotonic(), "running"
            s.pid, s.host, s.node, s.version = p["pid"], p["host"], p["node"], p["code_version"]
            if s.version != self.ctx.code_version:
                log.warning("ray: job %s: task %s runs htlab %s, the server %s", jid, s.index, s.version,
                            self.ctx.code_version)
            return
        if kind == "start_runs":
            for rid, ep in p.items():
                if not ep:  # a fresh start: no stale checkpoint stays beside the new curve (as train_unit does)
                    shutil.rmtree(self.settings.run_dir(rid), ignore_errors=True)
            st.start_runs(jid, attempt, p, {rid: str(self.settings.run_dir(rid)) for rid in p},
                          s.version or self.ctx.code_version)
        elif kind == "progress":
            s.episodes = int(p["episodes_done"] or 0)
            self._report(p["phase"], curves=p["curves"], run_episodes=p["run_episodes"])
        elif kind == "checkpoint":
            for rid in p["run_ids"]:
                self._write_checkpoint(rid, p["files"][rid])
            st.run_checkpointed(jid, attempt, p["run_ids"], p["episode"])
        elif kind == "finish_runs":
            st.finish_runs(jid, attempt, p)
        elif kind == "evaluation":
            rid = p["run_id"]
            self.eval_ids[rid] = st.save_evaluation(jid, attempt, rid, protocol=p["protocol"], summary=p["summary"],
                                                    trials=p["trials"], code_version=s.version or
                                                    self.ctx.code_version, run_summary=p["run_summary"])
            self.progress.evals += 1
            self._report("evaluating")
        else:
            log.warning("ray: job %s: unknown message %r from task %s", jid, kind, s.index)

    def _report(self, phase: str | None, **kw) -> None:
        pr = self.progress
        pr.done = sum(s.episodes for s in self.shares)
        if self.storage.record_progress(self.jid, self.attempt, progress=min(pr.fraction, 0.999),
                                        episodes_done=pr.done, phase=phase, curves_new=kw.get("curves"),
                                        run_episodes=kw.get("run_episodes")):
            self._stop("cancel")
        self.last_write = time.monotonic()

    def _write_checkpoint(self, rid: int, files: dict[str, bytes]) -> None:
        d = self.settings.run_dir(rid)
        d.mkdir(parents=True, exist_ok=True)
        for name in CHECKPOINT_FILES:
            tmp = d / (name + ".tmp")
            tmp.write_bytes(files[name])
            os.replace(tmp, d / name)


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
        self._thread: threading.Thread | None = None
        self._lock = threading.Lock()
        self._started = False
        self.mailbox = None
        self._owns_ray = connect(self.address)  # here, so a bad address is a one-line error of `htlab serve`

    # ------------------------------------------------------------------ lifecycle
    def start(self) -> None:
        if self._started:
            return
        self._started = True
        self.recover_orphans()
        self.mailbox = new_mailbox()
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
                ray.kill(self.mailbox)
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
        while not self.stopping.wait(self.tick):
            try:
                for slot in self.slots:
                    held = self.drivers[slot]
                    if held is not None and not held[1].is_alive():
                        with self._lock:
                            self.history[held[0].jid] = [s.public() for s in held[0].shares]
                            while len(self.history) > 100:
                                self.history.pop(next(iter(self.history)))
                            self.drivers[slot] = held = None
                    if held is None and not self.stopping.is_set():
                        job = self.storage.claim_job(slot, os.getpid())
                        if job is not None:
                            driver = JobDriver(self, job)
                            t = threading.Thread(target=self._drive, args=(driver,), daemon=True,
                                                 name=f"htlab-ray-job{job['id']}")
                            with self._lock:
                                self.drivers[slot] = (driver, t)
                            t.start()
                if time.monotonic() - last_scan > 5:
                    self.recover_orphans()  # jobs of an earlier server or another executor whose worker died
                    last_scan = time.monotonic()
            except Exception as e:  # keep dispatching through transient database errors
                log.error("ray dispatcher: %s", one_line(e))

    @staticmethod
    def _drive(driver: JobDriver) -> None:
        outcome = driver.run()
        log.info("ray: job %s %s", driver.jid, outcome)
