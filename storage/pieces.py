"""SQL of the `pieces` table: a running job's work cut into pieces that any idle worker may run.

A piece belongs to one attempt of its job (`attempt`) and to one of that attempt's batches (`batch`: a
study's one batch of units, a search's stage one and then each rung); `idx` is the order pieces are
claimed in (longest first). Every function takes a connection inside a transaction.
"""

from __future__ import annotations

import sqlite3
from enum import StrEnum

from .jobs import JobLost
from .rows import clean, dumps, to_dict

JSON_FIELDS = ("spec", "result")
class PieceStatus(StrEnum):
    """The one list of a piece's statuses (the table's CHECK)."""

    queued = "queued"
    running = "running"
    done = "done"
    failed = "failed"
    cancelled = "cancelled"


PIECE_STATUSES = tuple(s.value for s in PieceStatus)


def insert(c: sqlite3.Connection, job_id: int, attempt: int, batch: int, specs: list[dict], now: float) -> None:
    c.executemany(
        "INSERT INTO pieces (job_id, attempt, batch, idx, spec, status, created_at, updated_at) "
        "VALUES (?, ?, ?, ?, ?, 'queued', ?, ?)",
        [(job_id, attempt, batch, i, dumps(s), now, now) for i, s in enumerate(specs)])


def of_batch(c: sqlite3.Connection, job_id: int, attempt: int, batch: int) -> list[dict]:
    rows = c.execute("SELECT * FROM pieces WHERE job_id = ? AND attempt = ? AND batch = ? ORDER BY idx",
                     (job_id, attempt, batch)).fetchall()
    return [to_dict(r, JSON_FIELDS) for r in rows]


def get(c: sqlite3.Connection, piece_id: int) -> dict | None:
    return to_dict(c.execute("SELECT * FROM pieces WHERE id = ?", (piece_id,)).fetchone(), JSON_FIELDS)


def update(c: sqlite3.Connection, piece_id: int, now: float, **fields) -> None:
    if "result" in fields:
        fields["result"] = dumps(clean(fields["result"]))
    fields["updated_at"] = now
    cols = ", ".join(f"{k} = ?" for k in fields)
    c.execute(f"UPDATE pieces SET {cols} WHERE id = ?", (*fields.values(), piece_id))


def forget_other_attempts(c: sqlite3.Connection, job_id: int, attempt: int) -> None:
    """An attempt plans its own pieces: those of earlier attempts go (their workers' writes are fenced)."""
    c.execute("DELETE FROM pieces WHERE job_id = ? AND attempt != ?", (job_id, attempt))


def close_job(c: sqlite3.Connection, job_id: int, now: float, keep: bool = False) -> None:
    """The job ended or went back to the queue: its queued pieces are cancelled (`keep`: left queued, for a
    requeue that keeps its attempt number, a shutdown's) and its running ones told to stop
    (`stop_requested`): their workers stop at their next write or heartbeat and end them."""
    if not keep:
        c.execute("UPDATE pieces SET status = 'cancelled', finished_at = ?, updated_at = ? WHERE job_id = ? "
                  "AND status = 'queued'", (now, now, job_id))
    c.execute("UPDATE pieces SET stop_requested = ?, updated_at = ? WHERE job_id = ? AND status = 'running' "
              "AND stop_requested IS NULL", (now, now, job_id))


WITH_JOB = ("SELECT pieces.*, jobs.status AS job_status, jobs.attempts AS job_attempt, jobs.cancel_requested "
            "AS cancel_requested, jobs.max_attempts AS max_attempts FROM pieces JOIN jobs ON jobs.id = pieces.job_id ")


def held(c: sqlite3.Connection, piece_id: int, worker: str) -> dict:
    """The piece row (with its job's status, attempt, cancel flag) if `worker` runs it, else JobLost."""
    row = c.execute(WITH_JOB + "WHERE pieces.id = ?", (piece_id,)).fetchone()
    if row is None or row["status"] != "running" or row["worker"] != worker:
        raise JobLost(f"piece {piece_id} is no longer held by {worker}")
    return to_dict(row, JSON_FIELDS)


def live(p: dict) -> bool:
    """Whether a held piece may still write for its job: not told to stop, its attempt still running."""
    return p["stop_requested"] is None and p["job_status"] == "running" and p["job_attempt"] == p["attempt"]


def fence(c: sqlite3.Connection, piece_id: int, worker: str) -> dict:
    """The piece row if `worker` runs it and may write for the job (`live`), else JobLost."""
    p = held(c, piece_id, worker)
    if not live(p):
        raise JobLost(f"piece {piece_id} of job {p['job_id']} was told to stop")
    return p


# A running job's load: the workers on it (its coordinator and the workers running its pieces). An idle
# worker takes the work of the job with the fewest (a queued job has none), the oldest job first on a tie.
LOADS = """
SELECT jobs.id AS job_id, jobs.attempts AS attempt,
       1 + (SELECT COUNT(DISTINCT p.worker) FROM pieces AS p WHERE p.job_id = jobs.id AND p.status = 'running'
            AND p.attempt = jobs.attempts AND p.worker IS NOT jobs.worker) AS load
FROM jobs WHERE jobs.status = 'running' AND jobs.cancel_requested IS NULL AND EXISTS (
    SELECT 1 FROM pieces AS q WHERE q.job_id = jobs.id AND q.attempt = jobs.attempts AND q.status = 'queued')
ORDER BY load, jobs.id
"""


def least_loaded(c: sqlite3.Connection) -> list[dict]:
    """Running jobs with queued pieces, the fewest workers first: [{job_id, attempt, load}]."""
    return [dict(r) for r in c.execute(LOADS)]


def claimable(c: sqlite3.Connection) -> bool:
    return c.execute("SELECT 1 FROM pieces JOIN jobs ON jobs.id = pieces.job_id WHERE pieces.status = 'queued' "
                     "AND jobs.status = 'running' AND pieces.attempt = jobs.attempts LIMIT 1").fetchone() is not None


def requeue(c: sqlite3.Connection, piece_id: int, now: float, note: str, tries: int | None = None) -> None:
    fields = {"status": "queued", "worker": None, "pid": None, "heartbeat": None, "stop_requested": None,
              "note": note}
    if tries is not None:
        fields["tries"] = tries
    update(c, piece_id, now, **fields)


def claim(c: sqlite3.Connection, job_id: int, attempt: int, worker: str, pid: int, now: float) -> dict | None:
    """The job's first queued piece of this attempt, now held by `worker`."""
    row = c.execute(
        "UPDATE pieces SET status = 'running', worker = ?, pid = ?, heartbeat = ?, started_at = ?, updated_at = ? "
        "WHERE id = (SELECT id FROM pieces WHERE job_id = ? AND attempt = ? AND status = 'queued' "
        "ORDER BY batch, idx LIMIT 1) RETURNING *", (worker, pid, now, now, now, job_id, attempt)).fetchone()
    return to_dict(row, JSON_FIELDS)


def running(c: sqlite3.Connection, worker: str | None = None) -> list[dict]:
    """Running pieces (of `worker`, or all), with their job's status, attempt and cancel flag."""
    q = WITH_JOB + "WHERE pieces.status = 'running'" + (" AND pieces.worker = ?" if worker else "")
    return [to_dict(r, JSON_FIELDS) for r in c.execute(q + " ORDER BY pieces.id", (worker,) if worker else ())]
