"""`JobContext`: the interface between job code and whoever runs it."""

from __future__ import annotations

import contextlib
import os
import select
import signal
import threading
from abc import ABC, abstractmethod
from collections.abc import Iterator
from pathlib import Path

from core.experiments.pipeline import Stopped
from storage import Storage
from storage.files import RunFiles

from ..settings import Settings


def one_line(e: BaseException) -> str:
    """An exception as one line: `Type: message` with its whitespace collapsed (job errors, notes, logs);
    one that carries its own `line` (a piece's error, recorded by the worker that ran it) gives that."""
    if isinstance(getattr(e, "line", None), str):
        return e.line
    msg = " ".join(str(e).split())
    return f"{type(e).__name__}: {msg}" if msg else type(e).__name__


class Stop(Stopped):
    """Raised inside job code to stop it between steps (core.experiments.pipeline stops on it too)."""


class Cancelled(Stop):
    """The user cancelled the job."""


class Interrupted(Stop):
    """The worker is shutting down; the job goes back to the queue and resumes from its checkpoint."""

    keep = True  # the pipeline checkpoints what was trained since the last checkpoint first


class Stopper:
    """A worker's stop requests (signals, cancel flags), checked by job code at safe points.

    `request()` may be called from a signal handler, so it takes no lock: a handler runs between two
    bytecodes of the main thread, and one that waited on a lock the interrupted code holds (a
    `threading.Event`'s, say, under a second SIGTERM) would wait forever. It sets a plain attribute and
    writes a byte to a pipe, which `wait()` selects on. Inside `interruptible()` (long calls with no safe
    points, like a 100 000-trial evaluation) it raises at once instead of waiting.
    """

    def __init__(self) -> None:
        self.reason: str | None = None  # "cancel" | "shutdown"
        self._interruptible = 0
        self._pipe: tuple[int, int] | None = None  # made by the first wait(): only a worker's loop waits

    def request(self, reason: str) -> None:
        if self.reason != "shutdown":
            self.reason = reason
        if self._pipe is not None:
            with contextlib.suppress(OSError):  # full (a wake is pending anyway) or closed
                os.write(self._pipe[1], b"!")
        if self._interruptible and threading.current_thread() is threading.main_thread():
            self.raise_if_stopped()

    def wait(self, timeout: float) -> None:
        """Sleep up to `timeout` seconds, or until a stop is requested (from a signal handler too)."""
        if self._pipe is None:
            self._pipe = os.pipe()
            for fd in self._pipe:
                os.set_blocking(fd, False)
        if self.reason is None:  # after the pipe exists: a request from here on wakes the select
            select.select([self._pipe[0]], [], [], timeout)
        self._drain()

    def _drain(self) -> None:
        if self._pipe is not None:
            with contextlib.suppress(OSError):
                while os.read(self._pipe[0], 4096):
                    pass

    def clear_cancel(self) -> None:
        if self.reason == "cancel":
            self.reason = None
            self._drain()

    def raise_if_stopped(self) -> None:
        if self.reason == "shutdown":
            raise Interrupted("worker shutting down")
        if self.reason == "cancel":
            raise Cancelled("cancelled")

    @contextlib.contextmanager
    def interruptible(self) -> Iterator[None]:
        self._interruptible += 1
        try:
            self.raise_if_stopped()
            yield
        finally:
            self._interruptible -= 1

    def install_signal_handlers(self) -> None:
        signal.signal(signal.SIGTERM, lambda *_: self.request("shutdown"))
        signal.signal(signal.SIGINT, signal.SIG_IGN)  # the parent decides; Ctrl-C reaches it


class JobContext(ABC):
    """Everything job code may do. `job` is the claimed job row (id, kind, request, plan, run_ids, attempts)."""

    job: dict
    checkpoint_every: int
    files: RunFiles  # where this context keeps its runs' checkpoints (storage/files.py)

    # -- reads
    @abstractmethod
    def run(self, run_id: int) -> dict: ...

    def run_dir(self, run_id: int) -> Path:
        return self.files.dir(run_id)

    @abstractmethod
    def evaluations_done(self) -> dict[int, int]:
        """run_id -> eval_id of the evaluations this job already stored (an earlier attempt)."""

    @abstractmethod
    def load_curve(self, run_id: int) -> list[dict]: ...

    @abstractmethod
    def load_evaluation(self, run_id: int, eval_id: int) -> dict:
        """A stored evaluation: its `summary` (core.evaluation.evaluate.report) and `trials` (rows per policy)."""

    # -- writes; each may raise Cancelled / Interrupted (stop requested) or storage.JobLost
    @abstractmethod
    def start_runs(self, from_episode: dict[int, int]) -> None: ...

    @abstractmethod
    def progress(self, fraction: float, *, episodes_done: int | None = None, phase: str | None = None,
                 curves: dict[int, list[dict]] | None = None, run_episodes: dict[int, int] | None = None) -> None:
        """Report progress (and new curve points); raises if the job should stop."""

    @abstractmethod
    def checkpointed(self, run_ids: list[int], episode: int) -> None: ...

    @abstractmethod
    def finish_runs(self, summaries: dict[int, dict]) -> None: ...

    @abstractmethod
    def save_evaluation(self, run_id: int, *, protocol: dict, summary: dict, trials: dict[str, list[dict]],
                        run_summary: dict) -> int: ...

    @abstractmethod
    def save_study(self, name: str, quick: bool, results: dict) -> None: ...

    def add_runs(self, runs_new: list[dict]) -> list[int]:
        """New runs of this job, planned while it runs (a search's rungs); their ids join job["run_ids"]."""
        raise NotImplementedError(f"{type(self).__name__} cannot add runs to a job")

    @abstractmethod
    def set_result(self, result: dict) -> None: ...

    @abstractmethod
    def note(self, text: str) -> None:
        """Set the job's note (what the dashboard shows beside its status), e.g. why a group restarted."""

    @abstractmethod
    def check_stop(self) -> None:
        """Raise Cancelled / Interrupted if the job should stop now."""

    def interruptible(self) -> contextlib.AbstractContextManager:
        """Wrap long calls with no safe points; a stop request may interrupt them."""
        return contextlib.nullcontext()


class StorageContext(JobContext):
    """A job run by a worker process on this machine, writing SQLite directly."""

    def __init__(self, storage: Storage, job: dict, settings: Settings, stopper: Stopper | None = None,
                 code_version: str = ""):
        self.storage, self.job, self.settings = storage, job, settings
        self.files = settings.files
        self.stopper = stopper or Stopper()
        self.attempt = int(job["attempts"])
        self.checkpoint_every = int(job["plan"].get("checkpoint_every") or settings.checkpoint_every)
        self.code_version = code_version

    def _flag(self, cancel_requested: bool) -> None:
        if cancel_requested:
            self.stopper.request("cancel")
        self.stopper.raise_if_stopped()

    def run(self, run_id: int) -> dict:
        r = self.storage.get_run(run_id)
        if r is None:
            raise LookupError(f"run {run_id} no longer exists")
        return r

    def evaluations_done(self) -> dict[int, int]:
        return {ev["run_id"]: ev["id"] for ev in self.storage.evaluations_for_job(self.job["id"])}

    def load_curve(self, run_id: int) -> list[dict]:
        return self.storage.curve(run_id)

    def load_evaluation(self, run_id: int, eval_id: int) -> dict:
        ev = self.storage.evaluation(run_id, eval_id)
        if ev is None:
            raise LookupError(f"evaluation {eval_id} of run {run_id} no longer exists")
        return ev

    def start_runs(self, from_episode: dict[int, int]) -> None:
        self.storage.start_runs(self.job["id"], self.attempt, from_episode,
                                {rid: str(self.run_dir(rid)) for rid in from_episode}, self.code_version)

    def progress(self, fraction, *, episodes_done=None, phase=None, curves=None, run_episodes=None) -> None:
        flag = self.storage.record_progress(self.job["id"], self.attempt, progress=fraction,
                                            episodes_done=episodes_done, phase=phase, curves_new=curves,
                                            run_episodes=run_episodes)
        self._flag(flag)

    def checkpointed(self, run_ids, episode) -> None:
        self.storage.run_checkpointed(self.job["id"], self.attempt, run_ids, episode)

    def finish_runs(self, summaries) -> None:
        self.storage.finish_runs(self.job["id"], self.attempt, summaries)

    def save_evaluation(self, run_id, *, protocol, summary, trials, run_summary) -> int:
        return self.storage.save_evaluation(self.job["id"], self.attempt, run_id, protocol=protocol,
                                            summary=summary, trials=trials, code_version=self.code_version,
                                            run_summary=run_summary)

    def save_study(self, name, quick, results) -> None:
        self.storage.save_study(self.job["id"], self.attempt, name, quick, results)

    def add_runs(self, runs_new) -> list[int]:
        ids = self.storage.add_job_runs(self.job["id"], self.attempt, runs_new)
        # as at submit (server/api/submit.py): a directory under a new id is a deleted database's leftover
        self.files.delete_all(ids)
        self.job["run_ids"] = list(self.job["run_ids"]) + ids
        return ids

    def set_result(self, result) -> None:
        self.storage.set_job_result(self.job["id"], self.attempt, result)

    def note(self, text) -> None:
        self.storage.set_note(self.job["id"], self.attempt, text)

    def check_stop(self) -> None:
        self.stopper.raise_if_stopped()

    def interruptible(self):
        return self.stopper.interruptible()
