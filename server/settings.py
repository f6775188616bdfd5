"""Server settings shared by the web process, the executor and its workers.

The API token is never serialised (`to_json` is what a worker gets on its command line,
visible to `ps`): workers do not need it.
"""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass, field
from pathlib import Path

from storage.files import RunFiles

MiB = 1 << 20
NOT_SHIPPED = ("token",)  # fields to_json leaves out


@dataclass(frozen=True)
class Settings:
    db_path: Path
    data_dir: Path | None = None  # checkpoints live in <data_dir>/runs/<run_id>/; default <db>.d
    executor: str = "local"
    workers: int = 1
    checkpoint_every: int = 100  # episodes between checkpoints of a training run
    max_attempts: int = 3  # a job whose worker dies this often is failed
    heartbeat_every: float = 2.0  # seconds between a worker's heartbeats
    stale_after: float = 60.0  # a running job without a heartbeat for this long is recovered
    cancel_grace: float = 5.0  # seconds a worker has to honour a cancel before SIGTERM
    kill_grace: float = 5.0  # seconds after SIGTERM before SIGKILL
    poll_interval: float = 0.5  # idle workers look for queued jobs this often
    worker_nice: int = 10  # workers run this much nicer than the server, Ray tasks at least this: the API first
    # -- limits and security of the web process (server/api/limits.py, server/api/security.py)
    max_queued: int = 100  # POST /api/jobs answers 429 while this many jobs are queued
    queue_retry_after: int = 30  # seconds, the Retry-After of that 429
    max_body_bytes: int = MiB  # larger request bodies get 413
    token: str | None = field(default=None, repr=False)  # API token (Authorization: Bearer)
    public_reads: bool = False  # with a token: GET/HEAD under /api open to anyone
    cors_origins: tuple[str, ...] = ()  # origins allowed by CORS; none = CORS off
    allowed_hosts: tuple[str, ...] = ()  # Host names answered; none = any (htlab serve: loopback names, no token)

    def __post_init__(self):
        object.__setattr__(self, "db_path", Path(self.db_path).resolve())
        dd = self.data_dir if self.data_dir is not None else Path(str(self.db_path) + ".d")
        object.__setattr__(self, "data_dir", Path(dd).resolve())
        object.__setattr__(self, "cors_origins", tuple(self.cors_origins or ()))
        object.__setattr__(self, "allowed_hosts", tuple(self.allowed_hosts or ()))
        if self.token == "":
            object.__setattr__(self, "token", None)

    @property
    def files(self) -> RunFiles:
        """The owner of every run's directory (storage/files.py)."""
        return RunFiles(self.data_dir)

    def run_dir(self, run_id: int) -> Path:
        return self.files.dir(run_id)

    def to_json(self) -> str:
        d = {k: v for k, v in dataclasses.asdict(self).items() if k not in NOT_SHIPPED}
        return json.dumps({k: str(v) if isinstance(v, Path) else v for k, v in d.items()})

    @classmethod
    def from_json(cls, text: str) -> Settings:
        return cls(**json.loads(text))
