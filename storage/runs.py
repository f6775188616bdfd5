"""SQL of the `runs` table."""

from __future__ import annotations

import sqlite3
from typing import Any

from .rows import dumps, to_dict

JSON_FIELDS = ("tags", "config", "summary")
SORTS = {
    "id": "runs.id", "created_at": "runs.created_at", "updated_at": "runs.updated_at", "preset": "runs.preset",
    "label": "runs.label", "status": "runs.status", "seed": "runs.seed",
    "score": "json_extract(runs.summary, '$.mean_score')",
    "failure_rate": "json_extract(runs.summary, '$.failure_rate')",
    "final_score": "json_extract(runs.summary, '$.score_last20')",
}


def insert(c: sqlite3.Connection, *, job_id: int | None, label: str, preset: str, tags: list[str], config: dict,
           seed: int, code_version: str, episodes_total: int, now: float, status: str = "queued") -> int:
    cur = c.execute(
        "INSERT INTO runs (job_id, label, preset, tags, config, seed, code_version, status, episodes_total, "
        "created_at, updated_at) VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
        (job_id, label, preset, dumps(tags), dumps(config), seed, code_version, status, episodes_total, now, now),
    )
    return int(cur.lastrowid)


def get(c: sqlite3.Connection, run_id: int) -> dict | None:
    return to_dict(c.execute("SELECT * FROM runs WHERE id = ?", (run_id,)).fetchone(), JSON_FIELDS)


def get_many(c: sqlite3.Connection, run_ids: list[int]) -> list[dict]:
    if not run_ids:
        return []
    rows = c.execute(f"SELECT * FROM runs WHERE id IN ({', '.join('?' * len(run_ids))})", run_ids).fetchall()
    by_id = {r["id"]: to_dict(r, JSON_FIELDS) for r in rows}
    return [by_id[i] for i in run_ids if i in by_id]


def select(c: sqlite3.Connection, *, status: list[str] | None = None, preset: str | None = None,
           tag: str | None = None, job_id: int | None = None, sort: str = "-id", limit: int = 100, offset: int = 0
           ) -> tuple[list[dict], int]:
    conds, args = [], []
    if status:
        conds.append(f"status IN ({', '.join('?' * len(status))})")
        args.extend(status)
    if preset:
        conds.append("preset = ?")
        args.append(preset)
    if tag:
        conds.append("EXISTS (SELECT 1 FROM json_each(runs.tags) WHERE json_each.value = ?)")
        args.append(tag)
    if job_id is not None:
        conds.append("job_id = ?")
        args.append(job_id)
    where = ("WHERE " + " AND ".join(conds)) if conds else ""
    desc = sort.startswith("-")
    col = SORTS[sort.lstrip("-")]
    order = f"{col} IS NULL, {col} {'DESC' if desc else 'ASC'}, runs.id {'DESC' if desc else 'ASC'}"
    total = c.execute(f"SELECT COUNT(*) FROM runs {where}", args).fetchone()[0]
    rows = c.execute(f"SELECT * FROM runs {where} ORDER BY {order} LIMIT ? OFFSET ?", (*args, limit, offset))
    return [to_dict(r, JSON_FIELDS) for r in rows], int(total)


def update(c: sqlite3.Connection, run_id: int, now: float, **fields: Any) -> None:
    for k in ("tags", "config", "summary"):
        if k in fields:
            fields[k] = dumps(fields[k])
    fields["updated_at"] = now
    cols = ", ".join(f"{k} = ?" for k in fields)
    c.execute(f"UPDATE runs SET {cols} WHERE id = ?", (*fields.values(), run_id))


def set_checkpoint(c: sqlite3.Connection, run_id: int, episode: int, now: float) -> None:
    """A stacked group's last round may run past a run's own episode count: clamp to it."""
    c.execute("UPDATE runs SET checkpoint_episode = MIN(?, episodes_total), updated_at = ? WHERE id = ?",
              (episode, now, run_id))


def merge_summary(c: sqlite3.Connection, run_id: int, patch: dict, now: float) -> None:
    row = c.execute("SELECT summary FROM runs WHERE id = ?", (run_id,)).fetchone()
    if row is None:
        return
    summary = to_dict(row, ("summary",))["summary"]
    summary.update(patch)
    update(c, run_id, now, summary=summary)


def set_status(c: sqlite3.Connection, run_ids: list[int], status: str, now: float, *,
               only_from: tuple[str, ...] | None = None, error: str | None = None) -> None:
    for rid in run_ids:
        q = "UPDATE runs SET status = ?, error = ?, updated_at = ? WHERE id = ?"
        args: list = [status, error, now, rid]
        if only_from:
            q += f" AND status IN ({', '.join('?' * len(only_from))})"
            args.extend(only_from)
        c.execute(q, args)


def delete(c: sqlite3.Connection, run_id: int) -> bool:
    return c.execute("DELETE FROM runs WHERE id = ?", (run_id,)).rowcount > 0
