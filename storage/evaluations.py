"""SQL of `evaluation_summaries` (one per evaluation of a run) and `evaluations` (one row per trial and policy)."""

from __future__ import annotations

import sqlite3

from .rows import clean, dumps, to_dict

JSON_FIELDS = ("protocol", "summary")


def insert(c: sqlite3.Connection, *, run_id: int, job_id: int | None, protocol: dict, summary: dict,
           trials: dict[str, list[dict]], code_version: str, now: float) -> int:
    cur = c.execute(
        "INSERT INTO evaluation_summaries (run_id, job_id, protocol, summary, code_version, created_at) "
        "VALUES (?, ?, ?, ?, ?, ?)",
        (run_id, job_id, dumps(clean(protocol)), dumps(clean(summary)), code_version, now),
    )
    eval_id = int(cur.lastrowid)
    for policy, rows in trials.items():
        c.executemany(
            "INSERT INTO evaluations (eval_id, run_id, policy, trial, score, completion_step, failed, "
            "completion_score) VALUES (?, ?, ?, ?, ?, ?, ?, ?)",
            [(eval_id, run_id, policy, int(r["trial"]), float(r["score"]),
              None if r["completion_step"] is None else int(r["completion_step"]), int(bool(r["failed"])),
              None if r.get("completion_score") is None else float(r["completion_score"]))
             for r in rows],
        )
    return eval_id


def get(c: sqlite3.Connection, eval_id: int) -> dict | None:
    return to_dict(c.execute("SELECT * FROM evaluation_summaries WHERE id = ?", (eval_id,)).fetchone(), JSON_FIELDS)


def latest(c: sqlite3.Connection, run_id: int) -> dict | None:
    row = c.execute("SELECT * FROM evaluation_summaries WHERE run_id = ? ORDER BY id DESC LIMIT 1",
                    (run_id,)).fetchone()
    return to_dict(row, JSON_FIELDS)


def for_run(c: sqlite3.Connection, run_id: int) -> list[dict]:
    rows = c.execute("SELECT * FROM evaluation_summaries WHERE run_id = ? ORDER BY id", (run_id,))
    return [to_dict(r, JSON_FIELDS) for r in rows]


def for_job(c: sqlite3.Connection, job_id: int) -> list[dict]:
    rows = c.execute("SELECT * FROM evaluation_summaries WHERE job_id = ? ORDER BY id", (job_id,))
    return [to_dict(r, JSON_FIELDS) for r in rows]


def trials(c: sqlite3.Connection, eval_id: int, policy: str | None = None,
           trial: int | None = None) -> dict[str, list[dict]]:
    """{policy: [row per trial]} of one evaluation; only `policy`'s rows, or only trial `trial`'s, if given."""
    q = "SELECT policy, trial, score, completion_step, failed, completion_score FROM evaluations WHERE eval_id = ?"
    args: list = [eval_id]
    if policy is not None:
        q += " AND policy = ?"
        args.append(policy)
    if trial is not None:
        q += " AND trial = ?"
        args.append(trial)
    out: dict[str, list[dict]] = {}
    for p, t, s, cs, f, only in c.execute(q + " ORDER BY policy, trial", args):
        out.setdefault(p, []).append({"trial": t, "score": s, "completion_step": cs, "failed": bool(f),
                                      "completion_score": only})
    return out
