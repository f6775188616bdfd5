"""The task side: a share of a job (some runs of its units, an evaluate job, a potential job) run as one Ray task.

A task runs the local workers' job code (server.jobs: `run_units`, `run_evaluate`, i.e. core.experiments.pipeline)
through a `TaskContext`: reads come with the task's arguments, and each write (runs started, a round's
curve points and progress, a checkpoint, runs finished, an evaluation) becomes a message posted, in order,
to the mailbox. Checkpoints are written to a scratch directory of the task's node and shipped as bytes.
"""

from __future__ import annotations

import contextlib
import os
import socket
import tempfile
from pathlib import Path
from typing import Any

import ray

from core.learning import checkpoint
from storage.files import RunFiles, remove_tree

from ...jobs import Cancelled, Interrupted, run_evaluate, run_potential
from ...jobs.context import JobContext
from ...jobs.units import run_units
from ...versioning import code_version
from .mailbox import Poster

CHECKPOINT_FILES = (checkpoint.STATE, checkpoint.CONFIG)  # written in this order, like core.learning.checkpoint.save


class TaskContext(JobContext):
    """A share of a job inside a Ray task.

    `spec`: job (id, kind, attempts, run_ids, plan with this share's units), job_key, task_key, runs (the run
    rows), checkpoints ({run_id: {file: bytes}}), evals_done ({run_id: eval_id}), checkpoint_every.
    """

    def __init__(self, spec: dict, mailbox, base: Path):
        self.spec, self.files = spec, RunFiles(base, flat=True)
        self.poster = Poster(mailbox, spec["job_key"], spec["task_key"])
        self.job = spec["job"]
        self.checkpoint_every = int(spec["checkpoint_every"])

    def post(self, kind: str, payload: Any = None) -> None:
        self.poster.post(kind, payload)

    # -- reads
    def run(self, run_id: int) -> dict:
        return self.spec["runs"][run_id]

    def evaluations_done(self) -> dict[int, int]:
        return dict(self.spec["evals_done"])

    def load_curve(self, run_id: int) -> list[dict]:
        raise NotImplementedError("a Ray task does not read curves; the server summarises")

    def load_evaluation(self, run_id: int, eval_id: int) -> dict:
        raise NotImplementedError("a Ray task does not read evaluations; the server summarises")

    # -- writes, shipped to the server in order
    def start_runs(self, from_episode: dict[int, int]) -> None:
        self.post("start_runs", dict(from_episode))

    def progress(self, fraction, *, episodes_done=None, phase=None, curves=None, run_episodes=None) -> None:
        self.post("progress", {"episodes_done": episodes_done, "phase": phase, "curves": curves,
                               "run_episodes": run_episodes})
        self.check_stop()

    def checkpointed(self, run_ids: list[int], episode: int) -> None:
        files = {rid: self.files.read(rid, CHECKPOINT_FILES) for rid in run_ids}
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

    def note(self, text) -> None:
        self.post("note", text)

    def check_stop(self) -> None:
        flag = self.poster.flag
        if flag == "cancel":
            raise Cancelled("cancelled")
        if flag == "shutdown":
            raise Interrupted("server shutting down")


def run_share(spec: dict, mailbox) -> dict:
    """The body of one Ray task: train (and evaluate) a share's units, or evaluate a run. Returns its status
    and the messages the driver has not acknowledged yet (normally none)."""
    import torch

    torch.set_num_threads(1)  # tiny networks: parallelism comes from the tasks (as with local workers)
    nicer_than_the_server(spec["nice"])
    base = Path(tempfile.mkdtemp(prefix="htlab-ray-task-"))
    ctx = TaskContext(spec, mailbox, base)
    try:
        ctx.post("hello", {"pid": os.getpid(), "host": socket.gethostname(), "code_version": code_version(),
                           "node": ray.get_runtime_context().get_node_id()})
        for rid, files in spec["checkpoints"].items():
            ctx.files.write(rid, files)
        ctx.check_stop()
        if spec["job"]["kind"] == "evaluate":
            run_evaluate.run(ctx)
        elif spec["job"]["kind"] == "potential":  # no run: the answer is the job's result
            ctx.post("result", run_potential.run(ctx))
        else:
            run_units(ctx)
        status = "done"
    except Cancelled:
        status = "cancelled"
    except Interrupted:
        status = "interrupted"
    finally:
        remove_tree(base)
    # the driver settles the task once it returns: everything it posted must be delivered, or come back here
    return {"status": status, "unacked": ctx.poster.settle(), "resent": ctx.poster.resent}


def nicer_than_the_server(nice: int) -> None:
    """At least `nice` (the server's Settings.worker_nice, as the local workers: on the server's node the API
    answers first). Set, not added: a Ray worker process runs many tasks, and os.nice would add up."""
    with contextlib.suppress(OSError, AttributeError):
        now = os.getpriority(os.PRIO_PROCESS, 0)
        if now < nice:
            os.setpriority(os.PRIO_PROCESS, 0, nice)


share_task = ray.remote(num_cpus=1, max_retries=0)(run_share)  # retries are the driver's: visible, resumed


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
