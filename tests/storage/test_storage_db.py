"""storage.db / storage.migrations: WAL, busy timeout, versioned schema, concurrent writers."""

from __future__ import annotations

import sqlite3
import threading

import pytest

from storage import SCHEMA_VERSION, Database, Storage, StorageError
from storage.migrations import MIGRATIONS, migrate


def test_open_sets_wal_busy_timeout_and_schema(tmp_path):
    db = Database(tmp_path / "h.sqlite")
    c = db.connection()
    assert c.execute("PRAGMA journal_mode").fetchone()[0] == "wal"
    assert c.execute("PRAGMA busy_timeout").fetchone()[0] >= 1000
    assert c.execute("PRAGMA foreign_keys").fetchone()[0] == 1
    assert db.schema_version() == SCHEMA_VERSION == len(MIGRATIONS)
    tables = {r[0] for r in c.execute("SELECT name FROM sqlite_master WHERE type = 'table'")}
    assert {"jobs", "runs", "curve_points", "evaluations", "evaluation_summaries", "studies"} <= tables
    assert db.integrity_check() == "ok"


def test_reopen_is_idempotent_and_keeps_data(tmp_path):
    s = Storage(tmp_path / "h.sqlite")
    job = s.create_job("train", {"x": 1})
    s.close()
    s2 = Storage(tmp_path / "h.sqlite")
    assert s2.get_job(job["id"])["request"] == {"x": 1}
    assert s2.schema_version() == SCHEMA_VERSION


def test_migrates_forward_from_an_older_version(tmp_path, monkeypatch):
    from storage import migrations

    path = tmp_path / "h.sqlite"
    sqlite3.connect(path).close()  # an empty file is version 0
    s = Storage(path)
    job = s.create_job("train", {"kept": True})
    s.close()
    # a later release adds a migration: opening the old file runs only the new step, keeping the data
    v2 = "ALTER TABLE runs ADD COLUMN archived INTEGER NOT NULL DEFAULT 0;"
    monkeypatch.setattr(migrations, "MIGRATIONS", [*MIGRATIONS, v2])
    monkeypatch.setattr(migrations, "SCHEMA_VERSION", len(MIGRATIONS) + 1)
    s = Storage(path)
    assert s.schema_version() == len(MIGRATIONS) + 1
    with s.db.read() as c:
        assert "archived" in [r[1] for r in c.execute("PRAGMA table_info(runs)")]
    assert s.get_job(job["id"])["request"] == {"kept": True}
    Storage(path).close()  # and opening it again migrates nothing


def test_migrate_needs_nothing_when_current(tmp_path):
    path = tmp_path / "h.sqlite"
    Database(path).close()
    c = sqlite3.connect(path, isolation_level=None)
    c.execute("BEGIN IMMEDIATE")
    assert migrate(c) == SCHEMA_VERSION
    c.execute("COMMIT")


def test_newer_schema_is_refused_with_a_clear_error(tmp_path):
    path = tmp_path / "new.sqlite"
    Database(path).close()
    c = sqlite3.connect(path)
    c.execute(f"PRAGMA user_version={SCHEMA_VERSION + 1}")
    c.close()
    with pytest.raises(StorageError, match="newer than this htlab"):
        Database(path)


def test_missing_directory_is_a_storage_error(tmp_path):
    with pytest.raises(StorageError, match="does not exist"):
        Database(tmp_path / "nope" / "h.sqlite")


def test_write_rolls_back_on_error(tmp_path):
    s = Storage(tmp_path / "h.sqlite")
    with pytest.raises(RuntimeError), s.db.write() as c:
        c.execute("INSERT INTO jobs (kind, status, request, created_at, updated_at) "
                  "VALUES ('train', 'queued', '{}', 0, 0)")
        raise RuntimeError("boom")
    assert s.list_jobs()[1] == 0


def test_concurrent_writers_never_see_database_locked(tmp_path):
    path = tmp_path / "h.sqlite"
    Storage(path).close()
    errors: list[BaseException] = []

    def writer(k: int) -> None:
        s = Storage(path)  # own connections, like separate processes
        try:
            for i in range(40):
                s.create_job("train", {"writer": k, "i": i})
                s.list_jobs(limit=5)
        except BaseException as e:  # noqa: BLE001
            errors.append(e)
        finally:
            s.close()

    threads = [threading.Thread(target=writer, args=(k,)) for k in range(6)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert not errors
    s = Storage(path)
    assert s.list_jobs()[1] == 240
    assert s.integrity_check() == "ok"


def test_v2_widens_job_kinds_keeping_every_row(tmp_path, monkeypatch):
    """A version-1 database (kinds train/evaluate/study) with a job, a run and a study migrates to
    accept sweep and search jobs; nothing referencing `jobs` is lost (a table rebuild would cascade)."""
    from storage import migrations

    path = tmp_path / "v1.sqlite"
    monkeypatch.setattr(migrations, "MIGRATIONS", MIGRATIONS[:1])
    monkeypatch.setattr(migrations, "SCHEMA_VERSION", 1)
    s = Storage(path)
    job = s.create_job("study", {"study": "fig4a"})
    with s.db.write() as c:
        now = 1.0
        c.execute("INSERT INTO runs (job_id, label, config, seed, code_version, status, episodes_total, created_at, "
                  "updated_at) VALUES (?, 'r', '{}', 0, 'x', 'queued', 1, ?, ?)",
                  (job["id"], now, now))
        c.execute("INSERT INTO studies (job_id, name, quick, results, created_at) VALUES (?, 'fig4a', 1, '{}', ?)",
                  (job["id"], now))
    with pytest.raises(sqlite3.IntegrityError):
        s.create_job("sweep", {})
    s.close()
    monkeypatch.undo()
    s = Storage(path)
    assert s.schema_version() == SCHEMA_VERSION >= 2
    for kind in ("sweep", "search"):
        assert s.get_job(s.create_job(kind, {"k": kind})["id"])["kind"] == kind
    with pytest.raises(sqlite3.IntegrityError):
        s.create_job("nonsense", {})
    assert s.get_job(job["id"])["request"] == {"study": "fig4a"}
    assert s.get_study(job["id"])["name"] == "fig4a"
    with s.db.read() as c:
        assert c.execute("SELECT COUNT(*) FROM runs WHERE job_id = ?", (job["id"],)).fetchone()[0] == 1
    assert s.db.integrity_check() == "ok"
    s.close()
