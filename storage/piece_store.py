"""`PieceStore`: the reads and writes of pieces (storage/pieces.py), one short transaction each, mixed into
`Storage`.

The worker that claims a study, sweep or search job coordinates it (server/executors/farm.py): it plans
the job's pieces (`plan_pieces`), runs some itself (`claim_piece`) while idle workers take the others
(`claim_work`, which shares the workers out between the running jobs), and ends the job. A piece's writes
for its job (curve points, checkpoints, evaluations) are fenced twice: by the job's attempt, as every
worker write, and by the piece (`pieces.fence`: still held by this worker, not told to stop), so a piece
requeued, cancelled or planned again stops at its next write. Its own end (`finish_piece`,
`requeue_piece`) needs only that the worker still holds it.
"""

from __future__ import annotations

import time

from . import jobs, pieces, runs
from .jobs import JobLost
from .rows import to_dict


class PieceStore:
    db: object  # storage.db.Database, set by Storage

    # ------------------------------------------------------------------ the coordinator
    def plan_pieces(self, job_id: int, attempt: int, batch: int, specs: list[dict]) -> list[dict]:
        """The batch's pieces, queued. What this attempt already planned for the batch with the same specs is
        kept (a job requeued by a shutdown keeps its attempt number: its finished pieces stand, the rest go
        back to the queue); other attempts' pieces, and later batches planned differently, are dropped."""
        now = time.time()
        with self.db.write() as c:
            jobs.fence(c, job_id, attempt)
            pieces.forget_other_attempts(c, job_id, attempt)
            have = pieces.of_batch(c, job_id, attempt, batch)
            if [p["spec"] for p in have] != specs:
                c.execute("DELETE FROM pieces WHERE job_id = ? AND attempt = ? AND batch >= ?",
                          (job_id, attempt, batch))
                pieces.insert(c, job_id, attempt, batch, specs, now)
            else:
                c.execute("UPDATE pieces SET status = 'queued', worker = NULL, pid = NULL, heartbeat = NULL, "
                          "stop_requested = NULL, updated_at = ? WHERE job_id = ? AND attempt = ? AND batch = ? "
                          "AND status NOT IN ('done', 'queued')", (now, job_id, attempt, batch))
            return pieces.of_batch(c, job_id, attempt, batch)

    def batch_pieces(self, job_id: int, attempt: int, batch: int) -> list[dict]:
        with self.db.read() as c:
            return pieces.of_batch(c, job_id, attempt, batch)

    def job_pieces(self, job_id: int) -> list[dict]:
        """Every piece of the job's latest attempt that planned any (tests, the executor's info)."""
        with self.db.read() as c:
            rows = c.execute("SELECT * FROM pieces WHERE job_id = ? AND attempt = (SELECT MAX(attempt) FROM "
                             "pieces WHERE job_id = ?) ORDER BY batch, idx", (job_id, job_id)).fetchall()
            return [to_dict(r, pieces.JSON_FIELDS) for r in rows]

    def claim_piece(self, job_id: int, attempt: int, worker: str, pid: int) -> dict | None:
        """The coordinator takes a queued piece of its own job (before any other job's)."""
        with self.db.write() as c:
            jobs.fence(c, job_id, attempt)
            return pieces.claim(c, job_id, attempt, worker, pid, time.time())

    # ------------------------------------------------------------------ every worker
    def has_work(self) -> bool:
        with self.db.read() as c:
            return jobs.has_queued(c) or pieces.claimable(c)

    def claim_work(self, worker: str, pid: int) -> tuple[str, dict, dict] | None:
        """What an idle worker does next: ("job", job, job) for the oldest queued job, else ("piece", piece,
        its job) for a queued piece of the running job with the fewest workers on it (the oldest on a tie),
        or None. A queued job always comes first: every running job already has its coordinator."""
        if not self.has_work():  # idle polls stay reads: no write lock taken
            return None
        now = time.time()
        with self.db.write() as c:
            job = jobs.claim(c, worker, pid, now)
            if job is not None:
                return "job", job, job
            for load in pieces.least_loaded(c):
                piece = pieces.claim(c, load["job_id"], load["attempt"], worker, pid, now)
                if piece is not None:
                    return "piece", piece, jobs.get(c, load["job_id"])
            return None

    def piece_heartbeat(self, piece_id: int, worker: str) -> str | None:
        """Keep a running piece's heartbeat fresh. Returns "cancel" when its job is being cancelled, "gone"
        when it should stop for another reason (its job ended or was requeued, it was taken back), else None."""
        now = time.time()
        with self.db.write() as c:
            try:
                p = pieces.held(c, piece_id, worker)
            except JobLost:
                return "gone"
            pieces.update(c, piece_id, now, heartbeat=now)
            if p["cancel_requested"] is not None:
                return "cancel"
            return None if pieces.live(p) else "gone"

    def record_piece(self, piece_id: int, worker: str, *, done: int | None = None,
                     curves_new: dict[int, list[dict]] | None = None,
                     run_episodes: dict[int, int] | None = None) -> bool:
        """A round of a piece: its runs' curve points and episodes, and the piece's count of work done
        (episodes, or potentials solved), atomically; the coordinator adds the pieces up for the job.
        Returns whether cancel was requested."""
        now = time.time()
        with self.db.write() as c:
            p = pieces.fence(c, piece_id, worker)
            runs.record_round(c, now, curves_new, run_episodes)
            fields: dict = {"heartbeat": now}
            if done is not None:
                fields["done"] = int(done)
            pieces.update(c, piece_id, now, **fields)
            return p["cancel_requested"] is not None

    def finish_piece(self, piece_id: int, worker: str, status: str, *, result: dict | None = None,
                     error: str | None = None) -> None:
        """done (with its result), failed (with its one-line error) or cancelled, by the worker holding it."""
        if status not in ("done", "failed", "cancelled"):
            raise ValueError("status: must be one of done, failed, cancelled")
        now = time.time()
        with self.db.write() as c:
            pieces.held(c, piece_id, worker)
            pieces.update(c, piece_id, now, status=status, finished_at=now, error=error,
                          **({"result": result} if result is not None else {}))

    def requeue_piece(self, piece_id: int, worker: str, note: str) -> None:
        """The worker gives its piece back without using a try (it is shutting down)."""
        now = time.time()
        with self.db.write() as c:
            pieces.held(c, piece_id, worker)
            pieces.requeue(c, piece_id, now, note)

    # ------------------------------------------------------------------ recovery
    def running_pieces(self, worker: str | None = None) -> list[dict]:
        with self.db.read() as c:
            return pieces.running(c, worker)

    def recover_pieces(self, reason: str, *, worker: str | None = None, piece_id: int | None = None,
                       count_try: bool = True) -> list[tuple[int, str]]:
        """Running pieces whose worker is gone (every piece of `worker`, or the one `piece_id`): back to the
        queue for the next idle worker, resuming from their runs' checkpoints, or failed once they used the
        job's max_attempts tries. A piece told to stop is just cancelled. [(piece id, what was done)]."""
        now = time.time()
        out = []
        with self.db.write() as c:
            for p in pieces.running(c, worker):
                if piece_id is not None and p["id"] != piece_id:
                    continue
                tries = p["tries"] + (1 if count_try else 0)
                if not pieces.live(p):
                    pieces.update(c, p["id"], now, status="cancelled", finished_at=now, note=reason)
                    out.append((p["id"], "cancelled"))
                elif tries >= p["max_attempts"]:
                    pieces.update(c, p["id"], now, status="failed", finished_at=now, tries=tries, note=reason,
                                  error=f"{reason}; gave up after {tries} tries")
                    out.append((p["id"], "failed"))
                else:
                    pieces.requeue(c, p["id"], now, f"{reason}; requeued after try {tries} of {p['max_attempts']}, "
                                   "resumes from its last checkpoint", tries=tries)
                    out.append((p["id"], "requeued"))
        return out
