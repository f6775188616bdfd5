"""`PieceContext`: one piece of a job (some of its units' runs, or some of a search's potentials) run by
any local worker, the job's coordinator included (server/executors/farm.py plans the pieces).

It is the job's `StorageContext` with two differences: every write is fenced by the piece as well as by the
job's attempt (a piece requeued, cancelled or planned again stops at its next write), and progress is the
piece's own (`Storage.record_piece`: its runs' curve points and episodes, and its count of work done),
which the coordinator adds up for the job. What only the coordinator does (a study's summary, the job's
result, a search's new runs) is not for a piece.
"""

from __future__ import annotations

from collections.abc import Callable

from storage import Storage

from ..settings import Settings
from .context import Stopper, StorageContext


class PieceContext(StorageContext):
    def __init__(self, storage: Storage, job: dict, piece: dict, worker: str, settings: Settings,
                 stopper: Stopper | None = None, code_version: str = "", on_write: Callable[[], None] | None = None):
        spec = piece["spec"]
        job = {**job, "plan": {**job["plan"], "units": spec.get("units", [])},
               "run_ids": [rid for u in spec.get("units", []) for rid in u["runs"]]}
        super().__init__(storage, job, settings, stopper, code_version)
        self.piece, self.worker = piece, worker
        self.fenced = (int(piece["id"]), worker)
        self.on_write = on_write  # the coordinator's: add the pieces up for the job now and then

    @property
    def spec(self) -> dict:
        return self.piece["spec"]

    def _wrote(self) -> None:
        if self.on_write is not None:
            self.on_write()

    def start_runs(self, from_episode: dict[int, int]) -> None:
        self.storage.start_runs(self.job["id"], self.attempt, from_episode,
                                {rid: str(self.run_dir(rid)) for rid in from_episode}, self.code_version,
                                piece=self.fenced)

    def progress(self, fraction, *, episodes_done=None, phase=None, curves=None, run_episodes=None) -> None:
        flag = self.storage.record_piece(*self.fenced, done=episodes_done, curves_new=curves,
                                         run_episodes=run_episodes)
        self._flag(flag)
        self._wrote()

    def checkpointed(self, run_ids, episode) -> None:
        self.storage.run_checkpointed(self.job["id"], self.attempt, run_ids, episode, piece=self.fenced)

    def finish_runs(self, summaries) -> None:
        self.storage.finish_runs(self.job["id"], self.attempt, summaries, piece=self.fenced)

    def save_evaluation(self, run_id, *, protocol, summary, trials, run_summary) -> int:
        eid = self.storage.save_evaluation(self.job["id"], self.attempt, run_id, protocol=protocol, summary=summary,
                                           trials=trials, code_version=self.code_version, run_summary=run_summary,
                                           piece=self.fenced)
        self._wrote()
        return eid

    def solved(self, done: int) -> None:
        """Potentials solved so far (a stage-one piece's progress)."""
        self._flag(self.storage.record_piece(*self.fenced, done=done))
        self._wrote()

    def save_study(self, name, quick, results) -> None:
        raise NotImplementedError("the job's coordinator saves its summary, not a piece")

    def add_runs(self, runs_new) -> list[int]:
        raise NotImplementedError("the job's coordinator plans its runs, not a piece")

    def set_result(self, result) -> None:
        raise NotImplementedError("the job's coordinator sets its result, not a piece")
