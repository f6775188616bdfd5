"""htlab's SQLite storage: the only code that writes SQL (see storage/store.py)."""

from .db import Database
from .errors import StorageError
from .files import RunFiles
from .jobs import ACTIVE, FINAL, KINDS, STATUSES, JobKind, JobLost, JobStatus
from .migrations import SCHEMA_VERSION
from .pieces import PIECE_STATUSES, PieceStatus
from .store import RunBusy, Storage

__all__ = ["ACTIVE", "Database", "FINAL", "JobKind", "JobLost", "JobStatus", "KINDS", "PIECE_STATUSES", "PieceStatus",
           "RunBusy", "RunFiles", "SCHEMA_VERSION", "STATUSES", "Storage", "StorageError"]
