"""Schema, versioned with `PRAGMA user_version`: migration i takes the schema from
version i to i + 1. Opening a database runs the missing ones forward inside one
`BEGIN IMMEDIATE` transaction, so concurrent openers never both migrate.

Timestamps are Unix seconds (REAL); JSON columns hold UTF-8 JSON text.
"""

from __future__ import annotations

import sqlite3

from .errors import StorageError

V1 = """
CREATE TABLE jobs (
    id               INTEGER PRIMARY KEY AUTOINCREMENT,
    kind             TEXT NOT NULL CHECK (kind IN ('train', 'evaluate', 'study')),
    status           TEXT NOT NULL CHECK (status IN ('queued', 'running', 'succeeded', 'failed', 'cancelled')),
    request          TEXT NOT NULL,               -- JSON: the request as accepted
    plan             TEXT NOT NULL DEFAULT '{}',  -- JSON: units of work (runs trained together, evaluation)
    result           TEXT NOT NULL DEFAULT '{}',  -- JSON: eval ids, study name, ...
    run_ids          TEXT NOT NULL DEFAULT '[]',  -- JSON list
    progress         REAL NOT NULL DEFAULT 0,     -- fraction 0..1
    progress_start   REAL NOT NULL DEFAULT 0,     -- fraction when the current attempt started (for the ETA)
    phase            TEXT,                        -- training | evaluating | summarizing
    episodes_done    INTEGER NOT NULL DEFAULT 0,
    episodes_total   INTEGER NOT NULL DEFAULT 0,
    pid              INTEGER,
    worker           TEXT,                        -- executor:host:worker-id of the claimant
    heartbeat        REAL,
    cancel_requested REAL,                        -- when cancel was asked for
    error            TEXT,
    note             TEXT,                        -- last requeue / recovery message
    attempts         INTEGER NOT NULL DEFAULT 0,
    max_attempts     INTEGER NOT NULL DEFAULT 3,
    created_at       REAL NOT NULL,
    started_at       REAL,
    finished_at      REAL,
    updated_at       REAL NOT NULL
);
CREATE INDEX jobs_status ON jobs (status, id);

CREATE TABLE runs (
    id                 INTEGER PRIMARY KEY AUTOINCREMENT,
    job_id             INTEGER REFERENCES jobs (id) ON DELETE SET NULL,
    label              TEXT NOT NULL DEFAULT '',
    preset             TEXT NOT NULL DEFAULT '',
    tags               TEXT NOT NULL DEFAULT '[]',  -- JSON list of strings
    config             TEXT NOT NULL,               -- JSON: the full TrainConfig
    seed               INTEGER NOT NULL,
    code_version       TEXT NOT NULL,
    status             TEXT NOT NULL CHECK (status IN ('queued', 'running', 'succeeded', 'failed', 'cancelled')),
    episodes_done      INTEGER NOT NULL DEFAULT 0,
    episodes_total     INTEGER NOT NULL,
    checkpoint_dir     TEXT,
    checkpoint_episode INTEGER,
    summary            TEXT NOT NULL DEFAULT '{}',  -- JSON: last-20 means, evaluation mean score, failure rate, ...
    error              TEXT,
    created_at         REAL NOT NULL,
    updated_at         REAL NOT NULL
);
CREATE INDEX runs_job ON runs (job_id);
CREATE INDEX runs_status ON runs (status, id);
CREATE INDEX runs_preset ON runs (preset, id);

CREATE TABLE curve_points (
    run_id        INTEGER NOT NULL REFERENCES runs (id) ON DELETE CASCADE,
    episode       INTEGER NOT NULL,
    system_score  REAL NOT NULL,
    belief_reward REAL NOT NULL,
    agent_rewards TEXT NOT NULL,  -- JSON list: each agent's discounted belief reward
    epsilon       REAL NOT NULL,
    PRIMARY KEY (run_id, episode)
) WITHOUT ROWID;

CREATE TABLE evaluation_summaries (
    id           INTEGER PRIMARY KEY AUTOINCREMENT,
    run_id       INTEGER NOT NULL REFERENCES runs (id) ON DELETE CASCADE,
    job_id       INTEGER REFERENCES jobs (id) ON DELETE SET NULL,
    protocol     TEXT NOT NULL,  -- JSON: EvalConfig
    summary      TEXT NOT NULL,  -- JSON: {"team": {...}, "baselines": {name: {...}}}
    code_version TEXT NOT NULL,
    created_at   REAL NOT NULL
);
CREATE INDEX evaluation_summaries_run ON evaluation_summaries (run_id, id);

CREATE TABLE evaluations (
    eval_id         INTEGER NOT NULL REFERENCES evaluation_summaries (id) ON DELETE CASCADE,
    run_id          INTEGER NOT NULL REFERENCES runs (id) ON DELETE CASCADE,
    policy          TEXT NOT NULL,  -- team | random | stay | worst ...
    trial           INTEGER NOT NULL,
    score           REAL NOT NULL,
    completion_step INTEGER,        -- NULL: never complete
    failed          INTEGER NOT NULL,
    PRIMARY KEY (eval_id, policy, trial)
) WITHOUT ROWID;
CREATE INDEX evaluations_run ON evaluations (run_id);

CREATE TABLE studies (
    job_id     INTEGER PRIMARY KEY REFERENCES jobs (id) ON DELETE CASCADE,
    name       TEXT NOT NULL,
    quick      INTEGER NOT NULL,
    results    TEXT NOT NULL,  -- JSON: {"studies": {...}, "claims": [...], "runs": {label: run_id}}
    created_at REAL NOT NULL
);
"""


def _widen_kinds(c: sqlite3.Connection, old: tuple[str, ...], new: tuple[str, ...], to: int) -> None:
    """Let `jobs.kind` take the kinds `new` (it took `old`).

    Only the CHECK of `jobs.kind` widens. Rebuilding `jobs` would cascade-delete every run, evaluation and
    study that references it (DROP TABLE runs an implicit DELETE with foreign keys on, and a transaction
    cannot turn them off), so the table's SQL is edited in place: SQLite's documented procedure for
    loosening a CHECK, which changes nothing on disk (https://sqlite.org/lang_altertable.html, section 7).
    """
    def check(kinds):
        return "CHECK (kind IN (" + ", ".join(f"'{k}'" for k in kinds) + "))"

    (sql,) = c.execute("SELECT sql FROM sqlite_schema WHERE type = 'table' AND name = 'jobs'").fetchone()
    if check(old) not in sql:
        raise StorageError(f"jobs table has an unexpected kind constraint; cannot migrate to version {to}")
    sql = sql.replace(check(old), check(new))
    version = int(c.execute("PRAGMA schema_version").fetchone()[0])
    c.execute("PRAGMA writable_schema=ON")
    c.execute("UPDATE sqlite_schema SET sql = ? WHERE type = 'table' AND name = 'jobs'", (sql,))
    c.execute(f"PRAGMA schema_version={version + 1}")  # every connection re-reads the schema
    c.execute("PRAGMA writable_schema=OFF")


V1_KINDS = ("train", "evaluate", "study")
V2_KINDS = (*V1_KINDS, "sweep", "search")


def v2_explorations(c: sqlite3.Connection) -> None:
    """Job kinds `sweep` and `search` (their summaries go to `studies`, keyed by job id like a study's)."""
    _widen_kinds(c, V1_KINDS, V2_KINDS, 2)


def v5_potential_jobs(c: sqlite3.Connection) -> None:
    """Job kind `potential`: a team's potential and planner score beyond what a request computes (its answer
    is the job's `result`)."""
    _widen_kinds(c, V2_KINDS, (*V2_KINDS, "potential"), 5)


# Each trial's completion-only score (the discounted system score with system_w = 0; NULL: evaluated before
# version 3). Adding a nullable column rewrites nothing.
V3 = """
ALTER TABLE evaluations ADD COLUMN completion_score REAL;
"""

# Pieces of running jobs (issue 23): a study, sweep or search job's work cut so that every idle worker can
# take part (storage/pieces.py, storage/piece_store.py). A new table: nothing existing is rewritten.
V4 = """
CREATE TABLE pieces (
    id             INTEGER PRIMARY KEY AUTOINCREMENT,
    job_id         INTEGER NOT NULL REFERENCES jobs (id) ON DELETE CASCADE,
    attempt        INTEGER NOT NULL,            -- the job's attempt that planned it
    batch          INTEGER NOT NULL,            -- the attempt's batch: a study's one, a search's stage one, each rung
    idx            INTEGER NOT NULL,            -- the order pieces are taken in (longest first)
    spec           TEXT NOT NULL,               -- JSON: {"units": [...]} or {"potentials": {...}}
    status         TEXT NOT NULL CHECK (status IN ('queued', 'running', 'done', 'failed', 'cancelled')),
    worker         TEXT,                        -- executor:host:server pid:slot of the worker running it
    pid            INTEGER,
    heartbeat      REAL,
    stop_requested REAL,                        -- when its job ended or went back to the queue while it ran
    tries          INTEGER NOT NULL DEFAULT 0,  -- workers that died running it
    done           INTEGER NOT NULL DEFAULT 0,  -- its work done: episodes, or potentials solved
    result         TEXT NOT NULL DEFAULT '{}',  -- JSON: what the coordinator reads back (a stage one's values)
    error          TEXT,
    note           TEXT,                        -- its last requeue or recovery
    created_at     REAL NOT NULL,
    started_at     REAL,
    finished_at    REAL,
    updated_at     REAL NOT NULL,
    UNIQUE (job_id, attempt, batch, idx)
);
CREATE INDEX pieces_status ON pieces (status, job_id);
"""

# a step is an SQL script or a function of the connection (inside the migrating transaction)
MIGRATIONS: list = [V1, v2_explorations, V3, V4, v5_potential_jobs]
SCHEMA_VERSION = len(MIGRATIONS)


def migrate(c: sqlite3.Connection) -> int:
    """Run the missing migrations; `c` must be inside a write transaction. Returns the new version."""
    version = int(c.execute("PRAGMA user_version").fetchone()[0])
    if version > SCHEMA_VERSION:
        raise StorageError(f"database schema version {version} is newer than this htlab ({SCHEMA_VERSION}); "
                           "upgrade htlab")
    for v in range(version, SCHEMA_VERSION):
        step = MIGRATIONS[v]
        if callable(step):
            step(c)
        else:
            for stmt in _statements(step):
                c.execute(stmt)
        c.execute(f"PRAGMA user_version={v + 1}")
    return SCHEMA_VERSION


def _statements(script: str) -> list[str]:
    """Split a script on statement boundaries (executescript would commit our transaction)."""
    out, buf = [], []
    for line in script.splitlines():
        line = line.split("--", 1)[0].rstrip()
        if not line:
            continue
        buf.append(line)
        if sqlite3.complete_statement("\n".join(buf)):
            out.append("\n".join(buf))
            buf = []
    if buf:
        raise ValueError("migration script ends mid-statement")
    return out
