"""SQL of the `runs` table, and the listing: filters, sorts and each run's brief built from its config in SQL."""

from __future__ import annotations

import json
import sqlite3
from typing import Any

from . import curves
from .rows import dumps, to_dict

JSON_FIELDS = ("tags", "config", "summary")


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


# A run's brief, computed in SQL from its config so a listing never reads (or ships) whole configs.
# The team key: one `f<fire>r<rescue>s<sensing>c<comm>[t<theta>]` per agent, joined by "-" (json_each walks the
# array in order). The scenario key: `<name or custom>:<houses>h:T<horizon>`.
_AGENT_KEY = ("'f' || json_extract(a.value, '$.fire') || 'r' || json_extract(a.value, '$.rescue') || 's' || "
              "json_extract(a.value, '$.sensing') || 'c' || json_extract(a.value, '$.comm') || "
              "COALESCE('t' || json_extract(a.value, '$.theta'), '')")
TEAM_KEY = f"(SELECT group_concat({_AGENT_KEY}, '-') FROM json_each(runs.config, '$.team.agents') AS a)"
SCENARIO_NAME = "COALESCE(NULLIF(json_extract(runs.config, '$.scenario.name'), ''), 'custom')"
SCENARIO_KEY = (f"({SCENARIO_NAME} || ':' || json_extract(runs.config, '$.scenario.houses') || 'h:T' || "
                "json_extract(runs.config, '$.scenario.horizon'))")
_AGENTS = ("(SELECT json_group_array(json_object('fire', json_extract(a.value, '$.fire'), "
           "'rescue', json_extract(a.value, '$.rescue'), 'sensing', json_extract(a.value, '$.sensing'), "
           "'comm', json_extract(a.value, '$.comm'), 'theta', json_extract(a.value, '$.theta'))) "
           "FROM json_each(runs.config, '$.team.agents') AS a)")
_SCENARIO_FIELDS = ("houses", "auxiliary", "horizon", "initial", "sudden_event", "deadline", "rescue", "levels")
BRIEF = ("json_object('team', json_object('key', " + TEAM_KEY + ", 'name', json_extract(runs.config, '$.team.name'), "
         "'agents', json(" + _AGENTS + ")), 'scenario', json_object('key', " + SCENARIO_KEY + ", 'name', "
         + SCENARIO_NAME + ", "
         + ", ".join(f"'{f}', json_extract(runs.config, '$.scenario.{f}')" for f in _SCENARIO_FIELDS)
         + ", 'channel', json_extract(runs.config, '$.scenario.comm.channel')), "
         "'reward', json_extract(runs.config, '$.reward'), 'episodes', json_extract(runs.config, '$.episodes'))")
LIST_COLUMNS = ("id, job_id, label, preset, tags, seed, code_version, status, episodes_done, episodes_total, "
                "checkpoint_dir, checkpoint_episode, summary, error, created_at, updated_at, " + BRIEF + " AS brief")
SORTS = {
    "id": "runs.id", "created_at": "runs.created_at", "updated_at": "runs.updated_at", "preset": "runs.preset",
    "label": "runs.label", "status": "runs.status", "seed": "runs.seed",
    "score": "json_extract(runs.summary, '$.mean_score')",
    "failure_rate": "json_extract(runs.summary, '$.failure_rate')",
    "final_score": "json_extract(runs.summary, '$.score_last20')",
    "team": TEAM_KEY, "scenario": SCENARIO_KEY, "episodes": "runs.episodes_done",
}


def _like(text: str) -> str:
    return "%" + text.replace("\\", "\\\\").replace("%", "\\%").replace("_", "\\_") + "%"


def where(*, status: list[str] | None = None, preset: str | None = None, tag: str | None = None,
          job_id: int | None = None, team: str | None = None, scenario: str | None = None,
          q: str | None = None) -> tuple[str, list]:
    """The WHERE clause of a runs filter. `scenario` matches the scenario key or its name; every word of `q`
    is a case-insensitive substring of the label or the preset, or (a word "12" or "#12") the run's id."""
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
    if team:
        conds.append(f"{TEAM_KEY} = ?")
        args.append(team)
    if scenario:
        conds.append(f"({SCENARIO_KEY} = ? OR {SCENARIO_NAME} = ?)")
        args.extend([scenario, scenario])
    for word in (q or "").split():
        ident = word.removeprefix("#")
        by_id = ident.isdecimal() and ident.isascii() and len(ident) <= 18  # "#12" or "12": also run 12 itself
        conds.append("(runs.label LIKE ? ESCAPE '\\' OR runs.preset LIKE ? ESCAPE '\\'"
                     + (" OR runs.id = ?)" if by_id else ")"))
        args.extend([_like(word), _like(word), *([int(ident)] if by_id else [])])
    return ("WHERE " + " AND ".join(conds)) if conds else "", args


def select(c: sqlite3.Connection, *, sort: str = "-id", limit: int = 100, offset: int = 0, brief: bool = False,
           **filters) -> tuple[list[dict], int]:
    """One page of runs and the count of all that match. With `brief`, rows carry `brief` (team, scenario,
    reward, episodes of the config, built in SQL) instead of the full `config`."""
    cond, args = where(**filters)
    desc = sort.startswith("-")
    col = SORTS[sort.lstrip("-")]
    order = f"{col} IS NULL, {col} {'DESC' if desc else 'ASC'}, runs.id {'DESC' if desc else 'ASC'}"
    total = c.execute(f"SELECT COUNT(*) FROM runs {cond}", args).fetchone()[0]
    # The page's ids first, then its rows: a sorter holds whole result rows, so selecting the columns (and
    # the brief) in the sorting query would build them for every matching run, not just the page's.
    ids = [r[0] for r in c.execute(f"SELECT id FROM runs {cond} ORDER BY {order} LIMIT ? OFFSET ?",
                                   (*args, limit, offset))]
    if not ids:
        return [], int(total)
    cols = LIST_COLUMNS if brief else "*"
    rows = c.execute(f"SELECT {cols} FROM runs WHERE id IN ({', '.join('?' * len(ids))})", ids)
    by_id = {r["id"]: to_dict(r, (*JSON_FIELDS, "brief")) for r in rows}
    return [by_id[i] for i in ids], int(total)


def select_ids(c: sqlite3.Connection, *, limit: int, **filters) -> tuple[list[int], int]:
    """The ids of the runs that match, newest first (at most `limit`), and the count of all that match."""
    cond, args = where(**filters)
    total = c.execute(f"SELECT COUNT(*) FROM runs {cond}", args).fetchone()[0]
    ids = [r[0] for r in c.execute(f"SELECT id FROM runs {cond} ORDER BY id DESC LIMIT ?", (*args, limit))]
    return ids, int(total)


def facets(c: sqlite3.Connection) -> dict[str, list[dict]]:
    """What the filters can be set to, each with its count of runs: teams (with their agents, for the
    display), scenarios, presets, tags, statuses."""
    teams = [{"key": k, "count": n, "agents": json.loads(a)} for k, n, a in c.execute(
        f"SELECT {TEAM_KEY} AS k, COUNT(*), MAX({_AGENTS}) FROM runs GROUP BY k ORDER BY k")]
    scen = [{"key": k, "name": name, "count": n} for k, name, n in c.execute(
        f"SELECT {SCENARIO_KEY} AS k, {SCENARIO_NAME}, COUNT(*) FROM runs GROUP BY k ORDER BY k")]
    presets = [{"key": k, "count": n} for k, n in c.execute(
        "SELECT preset, COUNT(*) FROM runs WHERE preset != '' GROUP BY preset ORDER BY preset")]
    tags = [{"key": k, "count": n} for k, n in c.execute(
        "SELECT t.value, COUNT(DISTINCT runs.id) FROM runs, json_each(runs.tags) AS t GROUP BY t.value "
        "ORDER BY t.value")]
    statuses = [{"key": k, "count": n} for k, n in c.execute(
        "SELECT status, COUNT(*) FROM runs GROUP BY status ORDER BY status")]
    return {"teams": teams, "scenarios": scen, "presets": presets, "tags": tags, "statuses": statuses}


def edit(c: sqlite3.Connection, run_id: int, now: float, **fields: Any) -> bool:
    """Set the fields a user owns (tags, label); False if the run is not there."""
    if c.execute("SELECT 1 FROM runs WHERE id = ?", (run_id,)).fetchone() is None:
        return False
    update(c, run_id, now, **fields)
    return True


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


def record_round(c: sqlite3.Connection, now: float, curves_new: dict[int, list[dict]] | None,
                 run_episodes: dict[int, int] | None) -> None:
    """One training round's writes to its runs, inside the caller's fenced transaction (a job's or a
    piece's): the new curve points, and each run's episodes done."""
    for rid, rows in (curves_new or {}).items():
        if rows:
            curves.upsert(c, rid, rows)
    for rid, n in (run_episodes or {}).items():
        update(c, rid, now, episodes_done=n)
