"""Helpers of the reliability tests: faults injected into SQLite honestly (the real write path fails the
way a full disk or a read-only database makes it fail), and the app served by uvicorn in a thread."""

from __future__ import annotations

import threading
import time

from storage.db import Database

# The long job of the fault tests plays episodes without gradient updates: the machinery under test
# (rounds, curve writes, checkpoints, recovery) is the same, the job just goes faster.
NO_UPDATES = {"learner": {"learning_starts": 1_000_000, "buffer_size": 2000, "hidden": [16]}}


def page_count(storage) -> int:
    with storage.db.read() as c:
        return int(c.execute("PRAGMA page_count").fetchone()[0])


class Pragmas:
    """While on, every connection of every Storage in this process runs `pragmas` before each transaction:
    `PRAGMA max_page_count=N` (the file cannot grow: SQLITE_FULL, "database or disk is full", exactly what
    a full disk gives) or `PRAGMA query_only=1` (SQLITE_READONLY, "attempt to write a readonly database",
    as a read-only file gives). `lift()` runs `undo` on them instead: the disk has room again."""

    def __init__(self, monkeypatch, pragmas: list[str], undo: list[str]):
        self.pragmas, self.undo, self.on = pragmas, undo, True
        real = Database.connection

        def connection(db):
            c = real(db)
            for p in (self.pragmas if self.on else self.undo):
                c.execute(p)
            return c

        monkeypatch.setattr(Database, "connection", connection)

    def lift(self) -> None:
        self.on = False


def disk_full(monkeypatch, storage) -> Pragmas:
    """The database file cannot grow past its current size."""
    return Pragmas(monkeypatch, [f"PRAGMA max_page_count={page_count(storage)}"], ["PRAGMA max_page_count=1073741823"])


def read_only(monkeypatch) -> Pragmas:
    return Pragmas(monkeypatch, ["PRAGMA query_only=1"], ["PRAGMA query_only=0"])


class ThreadServer:
    """The app behind uvicorn in a thread of this process, on a free loopback port (no workers)."""

    def __init__(self, app):
        import uvicorn
        from server_helpers import free_port

        self.port = free_port()
        self.url = f"http://127.0.0.1:{self.port}"
        self.server = uvicorn.Server(uvicorn.Config(app, host="127.0.0.1", port=self.port, log_level="warning",
                                                   lifespan="on"))
        self.thread = threading.Thread(target=self.server.run, name="uvicorn", daemon=True)
        self.thread.start()
        deadline = time.monotonic() + 30
        while not self.server.started:
            if time.monotonic() > deadline or not self.thread.is_alive():
                raise RuntimeError("uvicorn did not start")
            time.sleep(0.02)

    def stop(self) -> None:
        self.server.should_exit = True
        self.thread.join(15)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.stop()
