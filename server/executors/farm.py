"""A study, sweep or search job on every idle local worker: the worker that claims it coordinates, its
pieces run anywhere (issue 23).

`Farm` is what `run_units` and a search's stage one are for the job's coordinator: the job's units are cut
into pieces as `htlab reproduce` cuts its plans (server/executors/sizing.py `local_pieces`: each unit
whole when that keeps the workers busy, else near-equal stacks, longest first), and a search's
compositions into a few pieces per worker. The pieces go to SQLite (`Storage.plan_pieces`). The coordinator
runs its own job's pieces first; every idle worker takes pieces too (`Storage.claim_work`: a queued job
first, then the running job with the fewest workers on it), so a job alone uses every worker and several
jobs share them. Each piece trains its runs stacked, from their checkpoints, through the same job code as
a whole job (`server.jobs.execute_piece`), writing curves, checkpoints and evaluations as it goes; runs are
stacking-invariant, so the cut changes no number. The coordinator adds the pieces' work up for the job's
progress, raises the first failed piece's error, and, once every piece is done, goes on with the job's
own code (a study's summary, a search's next rung).

A piece whose worker dies is requeued alone, and resumes from its runs' checkpoints on the next worker
(the supervisor, server/executors/local.py); a cancel or the job's end cancels every open piece, and
their workers stop at their next write or heartbeat.
"""

from __future__ import annotations

import logging
import os
import time
from typing import TYPE_CHECKING

from core.experiments import pipeline
from core.learning.config import config_from_dict

from ..jobs.context import JobContext, StorageContext
from ..jobs.units import Progress
from . import sizing

if TYPE_CHECKING:
    from .worker import Worker

log = logging.getLogger("htlab.farm")
SOLVES_PER_WORKER = 4  # a search's compositions in about this many pieces per worker (solves differ in cost)
REPORT_EVERY = 0.5  # seconds between the coordinator's progress writes while pieces run


class PieceFailed(RuntimeError):
    """A piece another worker ran raised: the job fails with that piece's one-line error."""

    def __init__(self, line: str):
        super().__init__(line)
        self.line = line  # outcome.one_line gives it as it is


def unit_pieces(ctx: JobContext, units: list[dict], workers: int) -> list[dict]:
    """The units' runs cut for `workers` processes (sizing.local_pieces), longest first, as piece specs."""
    groups = []
    for u in units:
        cfgs = [config_from_dict(ctx.run(rid)["config"]) for rid in u["runs"]]
        labels = [str(rid) for rid in u["runs"]]
        groups.append(pipeline.Group(labels, labels, [c.seed for c in cfgs], cfgs, None, [False] * len(cfgs)))
    return [{"units": [{"runs": [int(lab) for lab in p.labels], "eval": units[i].get("eval")}]}
            for i, p in sizing.local_pieces(groups, workers)]


class Farm:
    """The pieces of the job one worker coordinates (`units` and `potentials`, given to server.jobs.execute)."""

    def __init__(self, worker: Worker, ctx: StorageContext):
        self.w, self.ctx, self.storage = worker, ctx, ctx.storage
        self.jid, self.attempt = int(ctx.job["id"]), ctx.attempt
        self.workers = max(1, int(worker.settings.workers))
        self.batch = 0
        self.ran: list[dict] = []  # every piece, as it ended (the job's result.pieces)
        self._report = None
        self._last = 0.0

    # -- what the job code calls
    def units(self, ctx: JobContext) -> dict[int, int]:
        """What server.jobs.units.run_units(ctx) does, as pieces: run_id -> eval_id of the evaluated runs."""
        units = ctx.job["plan"]["units"]
        evaluated = [rid for u in units if u.get("eval") for rid in u["runs"]]
        progress = Progress(ctx, sum(ctx.run(rid)["episodes_total"] for u in units for rid in u["runs"]),
                            len(evaluated))

        def report(rows: list[dict]) -> None:
            progress.done = sum(int(r["done"]) for r in rows)
            progress.evals = sum(1 for rid in ctx.evaluations_done() if rid in set(evaluated))
            progress.report("training" if progress.done < progress.total else "evaluating")

        self._batch(unit_pieces(ctx, units, self.workers), report)
        done = ctx.evaluations_done()
        return {rid: done[rid] for rid in evaluated}

    def potentials(self, space, comps: list, on_progress=None, check_stop=None) -> list[dict]:
        """A search's stage one: the potential of each composition, solved in pieces on the workers."""
        chunks = [comps[s] for s in pipeline.stacks(len(comps), -(-len(comps) // (SOLVES_PER_WORKER * self.workers)))]
        specs = [{"potentials": {"space": space.to_dict(), "comps": [list(map(list, c)) for c in chunk]}}
                 for chunk in chunks]

        def report(rows: list[dict]) -> None:
            if on_progress is not None:
                on_progress(sum(int(r["done"]) for r in rows), len(comps))

        rows = self._batch(specs, report)
        return [v for r in rows for v in r["result"]["values"]]

    # -- the loop
    def _batch(self, specs: list[dict], report) -> list[dict]:
        """Plan the pieces, run the job's own queued pieces here while idle workers take the others, and
        return the pieces once every one is done (raising the first failure)."""
        batch, self.batch = self.batch, self.batch + 1
        rows = self.storage.plan_pieces(self.jid, self.attempt, batch, specs)
        if len(rows) > 1:
            self.ctx.note(f"split into {len(rows)} pieces for up to {min(self.workers, len(rows))} local workers")
        self._report = lambda: report(self.storage.batch_pieces(self.jid, self.attempt, batch))
        try:
            while True:
                self.ctx.check_stop()
                piece = self.storage.claim_piece(self.jid, self.attempt, self.w.worker_id, os.getpid())
                if piece is not None:
                    self.w.run_own_piece(piece, self.ctx.job, self._maybe_report)
                    continue
                rows = self.storage.batch_pieces(self.jid, self.attempt, batch)
                report(rows)
                self._last = time.monotonic()
                failed = [r for r in rows if r["status"] == "failed"]
                if failed:
                    raise PieceFailed(failed[0]["error"] or f"piece {failed[0]['idx'] + 1} of {len(rows)} failed")
                if all(r["status"] == "done" for r in rows):
                    self.ran.extend(_public(r) for r in rows)
                    return rows
                self.w.stopper.wait(self.w.settings.poll_interval)  # pieces run elsewhere
        finally:
            self._report = None

    def _maybe_report(self) -> None:
        """After each write of the coordinator's own piece: the job's progress, every REPORT_EVERY s."""
        if self._report is not None and time.monotonic() - self._last >= REPORT_EVERY:
            self._last = time.monotonic()
            self._report()

    def summary(self) -> dict:
        return {"pieces": len(self.ran), "workers": len({p["worker"] for p in self.ran}), "ran": self.ran}


def _public(r: dict) -> dict:
    spec = r["spec"]
    what = ({"runs": [rid for u in spec["units"] for rid in u["runs"]]} if "units" in spec
            else {"potentials": len(spec["potentials"]["comps"])})
    ran = (r["started_at"], r["finished_at"])
    seconds = None if None in ran else round(ran[1] - ran[0], 2)
    return {"batch": r["batch"], "index": r["idx"], **what, "worker": r["worker"], "tries": r["tries"] + 1,
            "seconds": seconds}
