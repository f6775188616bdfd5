"""SQL of the `jobs` table. Every function takes a connection inside a transaction."""

from __future__ import annotations

import sqlite3
from enum import StrEnum
from typing import Any

from .rows import dumps, to_dict


class JobStatus(StrEnum):
    """The one list of job (and run) statuses: the schema's CHECK, the API's enums and filters use it."""

    queued = "queued"
    running = "running"
    succeeded = "succeeded"
    failed = "failed"
    cancelled = "cancelled"


class JobKind(StrEnum):
    """The one list of job kinds."""

    train = "train"
    evaluate = "evaluate"
    study = "study"
    sweep = "sweep"  # one or two fields varied over values x seeds (core.experiments.sweep)
    search = "search"  # a design search over team compositions (core.experiments.search)
    potential = "potential"  # a team's potential and planner score, beyond what a request computes


STATUSES = tuple(s.value for s in JobStatus)
FINAL = (JobStatus.succeeded.value, JobStatus.failed.value, JobStatus.cancelled.value)
ACTIVE = (JobStatus.queued.value, JobStatus.running.value)
KINDS = tuple(k.value for k in JobKind)
JSON_FIELDS = ("request", "plan", "result", "run_ids")


class JobLost(RuntimeError):
    """The job is no longer held by this attempt (cancelled and finished, requeued, or claimed again)."""


def insert(c: sqlite3.Connection, kind: str, request: dict, plan: dict, run_ids: list[int], episodes_total: int,
           max_attempts: int, now: float) -> int:
    cur = c.execute(
        "INSERT INTO jobs (kind, status, request, plan, run_ids, episodes_total, max_attempts, created_at, "
        "updated_at) VALUES (?, 'queued', ?, ?, ?, ?, ?, ?, ?)",
        (kind, dumps(request), dumps(plan), dumps(run_ids), episodes_total, max_attempts, now, now),
    )
    return int(cur.lastrowid)


def update(c: sqlite3.Connection, job_id: int, now: float, **fields: Any) -> None:
    for k in ("request", "plan", "result", "run_ids"):
        if k in fields:
            fields[k] = dumps(fields[k])
    fields["updated_at"] = now
    cols = ", ".join(f"{k} = ?" for k in fields)
    c.execute(f"UPDATE jobs SET {cols} WHERE id = ?", (*fields.values(), job_id))


def get(c: sqlite3.Connection, job_id: int) -> dict | None:
    return to_dict(c.execute("SELECT * FROM jobs WHERE id = ?", (job_id,)).fetchone(), JSON_FIELDS)


def select(c: sqlite3.Connection, *, status: list[str] | None = None, kind: str | None = None,
           after_id: int | None = None, limit: int = 100, offset: int = 0, ascending: bool = False
           ) -> tuple[list[dict], int]:
    where, args = _where(status, kind, after_id)
    total = c.execute(f"SELECT COUNT(*) FROM jobs {where}", args).fetchone()[0]
    rows = c.execute(f"SELECT * FROM jobs {where} ORDER BY id {'ASC' if ascending else 'DESC'} LIMIT ? OFFSET ?",
                     (*args, limit, offset)).fetchall()
    return [to_dict(r, JSON_FIELDS) for r in rows], int(total)


def _where(status, kind, after_id) -> tuple[str, list]:
    conds, args = [], []
    if status:
        conds.append(f"status IN ({', '.join('?' * len(status))})")
        args.extend(status)
    if kind:
        conds.append("kind = ?")
        args.append(kind)
    if after_id is not None:
        conds.append("id > ?")
        args.append(after_id)
    return ("WHERE " + " AND ".join(conds)) if conds else "", args


def counts(c: sqlite3.Connection) -> dict[str, int]:
    out = dict.fromkeys(STATUSES, 0)
    for status, n in c.execute("SELECT status, COUNT(*) FROM jobs GROUP BY status"):
        out[status] = int(n)
    return out


def has_queued(c: sqlite3.Connection) -> bool:
    return c.execute("SELECT 1 FROM jobs WHERE status = 'queued' LIMIT 1").fetchone() is not None


def claim(c: sqlite3.Connection, worker: str, pid: int, now: float) -> dict | None:
    """Atomically take the oldest queued job (the caller holds the write lock)."""
    row = c.execute(
        "UPDATE jobs SET status = 'running', worker = ?, pid = ?, heartbeat = ?, attempts = attempts + 1, "
        "started_at = ?, progress_start = progress, error = NULL, updated_at = ? "
        "WHERE id = (SELECT id FROM jobs WHERE status = 'queued' ORDER BY id LIMIT 1) RETURNING *",
        (worker, pid, now, now, now),
    ).fetchone()
    return to_dict(row, JSON_FIELDS)


def fence(c: sqlite3.Connection, job_id: int, attempt: int) -> dict:
    """The job row if `attempt` still holds it, else JobLost."""
    row = c.execute("SELECT * FROM jobs WHERE id = ?", (job_id,)).fetchone()
    if row is None or row["status"] != "running" or row["attempts"] != attempt:
        raise JobLost(f"job {job_id} is no longer held by attempt {attempt}")
    return to_dict(row, JSON_FIELDS)


def running(c: sqlite3.Connection) -> list[dict]:
    return [to_dict(r, JSON_FIELDS) for r in c.execute("SELECT * FROM jobs WHERE status = 'running' ORDER BY id")]


def referencing_run(c: sqlite3.Connection, run_id: int, statuses: tuple[str, ...]) -> list[int]:
    q = (f"SELECT jobs.id FROM jobs, json_each(jobs.run_ids) AS r WHERE r.value = ? "
         f"AND jobs.status IN ({', '.join('?' * len(statuses))})")
    return [int(r[0]) for r in c.execute(q, (run_id, *statuses))]
