"""Server settings shared by the web process, the executor and its workers."""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass
from pathlib import Path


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

    def __post_init__(self):
        object.__setattr__(self, "db_path", Path(self.db_path).resolve())
        dd = self.data_dir if self.data_dir is not None else Path(str(self.db_path) + ".d")
        object.__setattr__(self, "data_dir", Path(dd).resolve())

    def run_dir(self, run_id: int) -> Path:
        return self.data_dir / "runs" / str(int(run_id))

    def to_json(self) -> str:
        d = dataclasses.asdict(self)
        return json.dumps({k: str(v) if isinstance(v, Path) else v for k, v in d.items()})

    @classmethod
    def from_json(cls, text: str) -> Settings:
        return cls(**json.loads(text))
