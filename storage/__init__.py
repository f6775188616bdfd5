"""htlab's SQLite storage: the only code that writes SQL (see storage/store.py)."""

from .db import Database, StorageError
from .jobs import FINAL, KINDS, STATUSES, JobLost
from .migrations import SCHEMA_VERSION
from .store import RunBusy, Storage

__all__ = ["Database", "FINAL", "JobLost", "KINDS", "RunBusy", "SCHEMA_VERSION", "STATUSES", "Storage",
           "StorageError"]
