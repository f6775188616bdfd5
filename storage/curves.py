"""SQL of `curve_points`: one row per training episode of a run."""

from __future__ import annotations

import json
import sqlite3

from .rows import clean, dumps


def upsert(c: sqlite3.Connection, run_id: int, rows: list[dict]) -> None:
    """Rows as the Trainer returns them (episode, system_score, belief_reward, agent_belief_rewards, epsilon)."""
    c.executemany(
        "INSERT OR REPLACE INTO curve_points (run_id, episode, system_score, belief_reward, agent_rewards, epsilon) "
        "VALUES (?, ?, ?, ?, ?, ?)",
        [(run_id, int(r["episode"]), float(r["system_score"]), float(r["belief_reward"]),
          dumps(clean(list(r["agent_belief_rewards"]))), float(r["epsilon"])) for r in rows],
    )


def truncate(c: sqlite3.Connection, run_id: int, from_episode: int) -> None:
    """Drop points at and after `from_episode` (written after the checkpoint a resumed run restarts from)."""
    c.execute("DELETE FROM curve_points WHERE run_id = ? AND episode >= ?", (run_id, from_episode))


def points(c: sqlite3.Connection, run_id: int, after: int | None = None, limit: int | None = None) -> list[dict]:
    q = "SELECT episode, system_score, belief_reward, agent_rewards, epsilon FROM curve_points WHERE run_id = ?"
    args: list = [run_id]
    if after is not None:
        q += " AND episode > ?"
        args.append(after)
    q += " ORDER BY episode"
    if limit is not None:
        q += " LIMIT ?"
        args.append(limit)
    return [{"episode": r[0], "system_score": r[1], "belief_reward": r[2], "agent_belief_rewards": json.loads(r[3]),
             "epsilon": r[4]} for r in c.execute(q, args)]


def last_episode(c: sqlite3.Connection, run_id: int) -> int | None:
    row = c.execute("SELECT MAX(episode) FROM curve_points WHERE run_id = ?", (run_id,)).fetchone()
    return None if row[0] is None else int(row[0])
