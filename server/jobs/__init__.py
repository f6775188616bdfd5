"""What a job does, independent of where it runs.

`execute(ctx)` runs a claimed job through a `JobContext` (the only way job code
talks to the world: reads of its runs, progress, curve points, checkpoints,
results). The local executor's workers give it a `StorageContext` that writes
SQLite directly; a remote executor (Ray) gives it a context that forwards the
same calls to the server, which stays the only writer. `units.train_unit` is
the piece a remote executor can farm out: one stacked group of runs.
"""

from .context import Cancelled, Interrupted, JobContext, Stop, StorageContext
from .execute import execute

__all__ = ["Cancelled", "Interrupted", "JobContext", "Stop", "StorageContext", "execute"]
