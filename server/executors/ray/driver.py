"""The server side of one job on Ray: `JobDriver` cuts it into shares (one Ray task each), writes what the
tasks report into SQLite and the server's checkpoint directory, retries lost tasks from their last
shipped checkpoint, escalates stops, and ends the job through the same outcome function as a local worker
(server/executors/outcome.py), then runs the job's own epilogue (a study's summary) with the same job code.
"""

from __future__ import annotations

import contextlib
import logging
import time
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import ray

from core.experiments import pipeline
from core.learning import checkpoint

from ...jobs import Cancelled, Interrupted, run_search, run_study, run_sweep, run_train
from ...jobs.context import JobContext, Stopper, StorageContext
from ...jobs.units import Progress
from ...versioning import code_version
from ..outcome import Backoff, one_line, run_job
from . import stage_one
from .cluster import cluster_cpus, task_size
from .mailbox import Inbox
from .tasks import CHECKPOINT_FILES, failure_kind, share_task, task_error

if TYPE_CHECKING:
    from .executor import RayExecutor

log = logging.getLogger("htlab.executor.ray")
INTERRUPTED = "server stopped (ray executor); resumes from its last checkpoint"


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
    resent: int = 0  # times it posted its unacknowledged messages again to a restarted mailbox
    leftovers: int = 0  # messages it returned because the driver had not acknowledged them at its end

    def public(self) -> dict:
        return {"index": self.index, "run_ids": self.run_ids, "status": self.status, "tries": self.tries + 1,
                "ended": self.ended, "pid": self.pid, "host": self.host, "node": self.node, "resent": self.resent,
                "leftovers": self.leftovers}


class JobDriver:
    """Runs one claimed job: its shares as Ray tasks, their messages into SQLite, then the job's epilogue."""

    def __init__(self, ex: RayExecutor, job: dict, slot: str = "ray"):
        self.ex, self.job = ex, job
        self.storage, self.settings = ex.storage, ex.settings
        self.jid, self.attempt = int(job["id"]), int(job["attempts"])
        self.job_key = f"{self.jid}:{self.attempt}"
        self.ctx = StorageContext(self.storage, job, self.settings, Stopper(), code_version())
        self.inbox = Inbox(ex.mailbox, self.job_key, ex.mailbox_epoch)
        self.retry = Backoff(self.settings.poll_interval, ex.stopping.is_set, f"ray {slot}")
        self.shares: list[Share] = []
        self.by_key: dict[str, Share] = {}
        self.runs: dict[int, dict] = {}
        self.progress: Progress | None = None
        self.eval_ids: dict[int, int] = {}
        self.stop_reason: str | None = None  # cancel | shutdown | abort
        self.stop_at = 0.0
        self.error: BaseException | None = None
        self.retries: list[dict] = []
        self.restarts_seen = 0  # mailbox restarts handled (flags set again)
        self.last_write = time.monotonic()

    # -- the job
    def run(self) -> str:
        log.info("ray: job %s (%s) attempt %s", self.jid, self.job["kind"], self.attempt)
        try:
            return run_job(self.storage, self.job, lambda: {**self._execute(), "ray": self.summary()}, self.retry,
                           interrupted_note=INTERRUPTED, max_attempts=self.settings.max_attempts)
        finally:
            self._abort()

    def _execute(self) -> dict:
        kind = self.job["kind"]
        if kind == "study":
            return run_study.run(self.ctx, units=self.farm_units)
        if kind == "sweep":
            return run_sweep.run(self.ctx, units=self.farm_units)
        if kind == "search":  # stage one as Ray tasks too, not in this driver (stage_one.py)
            return run_search.run(self.ctx, units=self.farm_units,
                                  potentials=lambda *a: stage_one.solve(self, *a))
        if kind == "train":
            return run_train.run(self.ctx, units=self.farm_units)
        if kind == "evaluate":
            return self.farm_evaluate()
        if kind == "potential":
            return self.farm_potential()
        raise ValueError(f"kind: unknown job kind {kind!r}")

    def farm_units(self, ctx: JobContext) -> dict[int, int]:
        """What `run_units` does, as one Ray task per share. Returns run_id -> eval_id of evaluated runs."""
        units = self.job["plan"]["units"]
        n = task_size([len(u["runs"]) for u in units], cluster_cpus(), self.ex.runs_per_task)
        for u in units:
            for sl in pipeline.stacks(len(u["runs"]), n):  # the one cut of every executor
                chunk = u["runs"][sl]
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

    def farm_potential(self) -> dict:
        """A potential job as one Ray task (its solve and simulation never run in the server's process)."""
        self.shares = [Share(0, [], None)]
        self.progress = Progress(self.ctx, 0, 1)
        self.result: dict | None = None
        self._loop()
        if self.result is None:
            raise RuntimeError("the potential task ended without its result")
        return self.result

    def summary(self) -> dict:
        return {"tasks": len(self.shares), "runs_per_task": self.ex.runs_per_task or "auto",
                "task_runs": [len(s.run_ids) for s in self.shares], "retries": self.retries,
                "hosts": sorted({s.host for s in self.shares if s.host}), "mailbox_restarts": self.inbox.restarts}

    # -- tasks
    def _spec(self, s: Share) -> dict:
        files = self.settings.files
        checkpoints = {rid: files.read(rid, CHECKPOINT_FILES) for rid in s.run_ids
                       if files.has(rid, CHECKPOINT_FILES)}
        plan = self.job["plan"] if s.units is None else {"units": s.units,
                                                          "checkpoint_every": self.ctx.checkpoint_every}
        job = {"id": self.jid, "kind": self.job["kind"], "attempts": self.attempt, "run_ids": s.run_ids,
               "plan": plan}
        return {"job": job, "job_key": self.job_key, "task_key": s.key,
                "runs": {rid: self.runs[rid] for rid in s.run_ids}, "checkpoints": checkpoints,
                "evals_done": {rid: self.eval_ids[rid] for rid in s.run_ids if rid in self.eval_ids},
                "checkpoint_every": self.ctx.checkpoint_every, "nice": self.settings.worker_nice}

    def _submit(self, s: Share) -> None:
        self.by_key.pop(s.key, None)
        self.inbox.forget(s.key)
        s.key = f"{self.job_key}:{s.index}:{s.tries}"
        self.by_key[s.key] = s
        self.inbox.track(s.key)
        s.started, s.escalated, s.status = None, 0, "pending"
        name = f"htlab-job{self.jid}-task{s.index}"
        s.ref = share_task.options(name=name).remote(self._spec(s), self.ex.mailbox)

    def _live(self) -> list[Share]:
        return [s for s in self.shares if s.ref is not None]

    def _loop(self) -> None:
        for s in self.shares:
            if s.status == "pending":  # farm_units may be called again (a search's rungs): new shares only
                self._submit(s)
        self._note_tasks()
        while live := self._live():
            refs = [s.ref for s in live]
            ready, _ = ray.wait(refs, num_returns=1, timeout=self.ex.tick)
            if ready:
                ready, _ = ray.wait(refs, num_returns=len(refs), timeout=0)
            self._drain()
            by_ref = {s.ref: s for s in live}
            for ref in ready:
                self._settle(by_ref[ref])
            self._watch()
        self._drain(timeout=1.0)  # tasks cancelled by force leave their last messages behind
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
            out = ray.get(ref)
        except Exception as e:
            kind, err = failure_kind(e), e
        else:
            self._deliver(self.inbox.accept((s.key, *m) for m in out["unacked"]))
            s.status, s.resent, s.leftovers = out["status"], out["resent"], len(out["unacked"])
            s.ended = "returned" if s.status == "done" else "flag"
            return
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
            self.storage.set_note(self.jid, self.attempt, note)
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
            self.storage.set_note(self.jid, self.attempt, f"running as {len(self.shares)} ray tasks (up to "
                                  f"{most} run{'s' if most != 1 else ''} stacked per task)")

    # -- stop: cooperative flag, then ray.cancel, then ray.cancel(force=True)
    def _stop(self, reason: str) -> None:
        rank = {None: 0, "shutdown": 1, "cancel": 2, "abort": 3}
        if rank[reason] <= rank[self.stop_reason]:
            return
        first = self.stop_reason is None
        self.stop_reason = reason
        if first:
            self.stop_at = time.monotonic()
        self._flag()
        for s in self._live():
            if s.started is None:  # not running yet: nothing to save, take it off the queue
                with contextlib.suppress(Exception):
                    ray.cancel(s.ref)
                s.escalated = 1

    def _flag(self) -> None:
        # fire and forget: the driver never waits on the mailbox (it may be restarting)
        self.ex.mailbox.flag.remote(self.job_key, "shutdown" if self.stop_reason == "shutdown" else "cancel")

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
    def _drain(self, timeout: float = 0.05) -> None:
        self._deliver(self.inbox.take(timeout))  # the mailbox answers in milliseconds, unless it is restarting
        if self.inbox.restarts > self.restarts_seen:  # a new, empty mailbox: it needs our stop flag again
            self.restarts_seen = self.inbox.restarts
            self.ex.mailbox_epoch = self.inbox.epoch  # what later jobs start from
            log.warning("ray: job %s: the mailbox restarted; tasks post again what it lost", self.jid)
            if self.stop_reason is not None:
                self._flag()

    def _deliver(self, messages) -> None:
        for task_key, kind, payload in messages:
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
            # a fresh start: no stale checkpoint stays beside the new curve (as train_unit does)
            self.settings.files.delete_all(rid for rid, ep in p.items() if not ep)
            st.start_runs(jid, attempt, p, self.settings.files.dirs(p), s.version or self.ctx.code_version)
        elif kind == "progress":
            s.episodes = int(p["episodes_done"] or 0)
            self._report(p["phase"], curves=p["curves"], run_episodes=p["run_episodes"])
        elif kind == "checkpoint":
            for rid in p["run_ids"]:
                self.settings.files.write(rid, p["files"][rid])
            st.run_checkpointed(jid, attempt, p["run_ids"], p["episode"])
        elif kind == "finish_runs":
            st.finish_runs(jid, attempt, p)
        elif kind == "note":
            st.set_note(jid, attempt, p)
        elif kind == "result":  # a potential job's answer
            self.result = p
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
        pr.done = sum(s.episodes for s in self.shares if s.run_ids and s.run_ids[0] in self.runs)  # this call's
        if self.storage.record_progress(self.jid, self.attempt, progress=min(pr.fraction, 0.999),
                                        episodes_done=pr.done, phase=phase, curves_new=kw.get("curves"),
                                        run_episodes=kw.get("run_episodes")):
            self._stop("cancel")
        self.last_write = time.monotonic()
