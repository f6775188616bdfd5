"""SQL of `studies`: the summary of a finished study job."""

from __future__ import annotations

import sqlite3

from .rows import clean, dumps, to_dict


def upsert(c: sqlite3.Connection, job_id: int, name: str, quick: bool, results: dict, now: float) -> None:
    c.execute("INSERT OR REPLACE INTO studies (job_id, name, quick, results, created_at) VALUES (?, ?, ?, ?, ?)",
              (job_id, name, int(bool(quick)), dumps(clean(results)), now))


def get(c: sqlite3.Connection, job_id: int) -> dict | None:
    d = to_dict(c.execute("SELECT * FROM studies WHERE job_id = ?", (job_id,)).fetchone(), ("results",))
    if d is not None:
        d["quick"] = bool(d["quick"])
    return d


def select(c: sqlite3.Connection, limit: int = 100, offset: int = 0) -> tuple[list[dict], int]:
    """Every study job, finished or not, newest first, with its name and whether results exist."""
    total = c.execute("SELECT COUNT(*) FROM jobs WHERE kind = 'study'").fetchone()[0]
    rows = c.execute(
        "SELECT jobs.id AS job_id, jobs.status, jobs.progress, jobs.request, jobs.created_at, jobs.finished_at, "
        "studies.name AS name, studies.quick AS quick, studies.job_id IS NOT NULL AS has_results "
        "FROM jobs LEFT JOIN studies ON studies.job_id = jobs.id WHERE jobs.kind = 'study' "
        "ORDER BY jobs.id DESC LIMIT ? OFFSET ?", (limit, offset)).fetchall()
    out = []
    for r in rows:
        d = to_dict(r, ("request",))
        req = d.pop("request")
        d["name"] = d["name"] or req.get("study") or req.get("name") or "custom"
        d["quick"] = bool(d["quick"]) if d["quick"] is not None else bool(req.get("quick", False))
        d["has_results"] = bool(d["has_results"])
        out.append(d)
    return out, int(total)
