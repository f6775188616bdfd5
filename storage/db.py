"""One SQLite database file shared by the web process and the workers.

WAL mode (readers never block the writer), a `busy_timeout` so a writer waits
for the lock instead of failing, and every write transaction opened with
`BEGIN IMMEDIATE` so two writers never deadlock upgrading a read lock. Each
thread gets its own connection; reads run in short deferred transactions (one
consistent snapshot, released at once).
"""

from __future__ import annotations

import contextlib
import sqlite3
import threading
import time
from collections.abc import Iterator
from pathlib import Path

from .errors import StorageError
from .migrations import migrate

BUSY_TIMEOUT_MS = 15_000


class Database:
    def __init__(self, path: str | Path, *, busy_timeout_ms: int = BUSY_TIMEOUT_MS, migrate_schema: bool = True):
        self.path = Path(path)
        self.busy_timeout_ms = busy_timeout_ms
        self._local = threading.local()
        self._all: list[sqlite3.Connection] = []
        self._lock = threading.Lock()
        if not self.path.parent.is_dir():
            raise StorageError(f"database directory {self.path.parent} does not exist")
        c = self.connection()
        try:
            mode = c.execute("PRAGMA journal_mode=WAL").fetchone()[0]
        except sqlite3.Error as e:
            raise StorageError(f"cannot open database {self.path}: {e}") from None
        if str(mode).lower() != "wal":
            raise StorageError(f"database {self.path}: could not switch to WAL mode (got {mode!r})")
        if migrate_schema:
            with self.write() as w:
                migrate(w)

    # -- connections
    def connection(self) -> sqlite3.Connection:
        c = getattr(self._local, "conn", None)
        if c is None:
            try:
                c = sqlite3.connect(self.path, timeout=self.busy_timeout_ms / 1000, isolation_level=None,
                                    check_same_thread=False)
            except sqlite3.Error as e:
                raise StorageError(f"cannot open database {self.path}: {e}") from None
            c.row_factory = sqlite3.Row
            c.execute(f"PRAGMA busy_timeout={int(self.busy_timeout_ms)}")
            c.execute("PRAGMA foreign_keys=ON")
            c.execute("PRAGMA synchronous=NORMAL")  # WAL + NORMAL: durable against process crashes
            self._local.conn = c
            with self._lock:
                self._all.append(c)
        return c

    def close(self) -> None:
        with self._lock:
            for c in self._all:
                with contextlib.suppress(sqlite3.Error):
                    c.close()
            self._all.clear()
        self._local = threading.local()

    # -- transactions
    @contextlib.contextmanager
    def read(self) -> Iterator[sqlite3.Connection]:
        """A short read transaction: one consistent snapshot, released on exit."""
        c = self.connection()
        c.execute("BEGIN DEFERRED")
        try:
            yield c
        finally:
            c.execute("COMMIT")

    @contextlib.contextmanager
    def write(self) -> Iterator[sqlite3.Connection]:
        """A write transaction holding the write lock from its first statement (`BEGIN IMMEDIATE`)."""
        c = self.connection()
        self._begin_immediate(c)
        try:
            yield c
        except BaseException:
            with contextlib.suppress(sqlite3.Error):
                c.execute("ROLLBACK")
            raise
        else:
            try:
                c.execute("COMMIT")
            except sqlite3.Error:
                with contextlib.suppress(sqlite3.Error):
                    c.execute("ROLLBACK")
                raise

    def _begin_immediate(self, c: sqlite3.Connection) -> None:
        # busy_timeout already waits; retry a few times on top of it for very long writers.
        deadline = time.monotonic() + 3 * self.busy_timeout_ms / 1000
        while True:
            try:
                c.execute("BEGIN IMMEDIATE")
                return
            except sqlite3.OperationalError as e:
                if "locked" not in str(e) and "busy" not in str(e):
                    raise StorageError(f"cannot write database {self.path}: {e}") from None
                if time.monotonic() > deadline:
                    raise
                time.sleep(0.05)

    def integrity_check(self) -> str:
        with self.read() as c:
            return c.execute("PRAGMA integrity_check").fetchone()[0]

    def schema_version(self) -> int:
        with self.read() as c:
            return int(c.execute("PRAGMA user_version").fetchone()[0])
