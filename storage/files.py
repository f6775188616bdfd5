"""A run's files on disk: the one owner of where they live and how they are removed.

Each run has one directory, `<root>/runs/<run_id>/`, holding its checkpoint (core/learning/checkpoint.py
decides what is inside; this module only places, copies and deletes it). The database keeps
the path in `runs.checkpoint_dir`; everything that needs the directory asks `RunFiles`.
Standard library only, like the rest of storage/: a worker without torch can still clean up.
"""

from __future__ import annotations

import os
import shutil
from collections.abc import Iterable, Mapping
from pathlib import Path


def remove_tree(path: str | os.PathLike) -> None:
    """Delete a directory and everything in it; a missing one is fine (deleting twice is not an error)."""
    shutil.rmtree(path, ignore_errors=True)


class RunFiles:
    """Run directories under one root (the server's data dir, or a Ray task's scratch dir)."""

    def __init__(self, root: str | os.PathLike, *, flat: bool = False):
        # flat: `<root>/<run_id>` (a scratch dir that holds nothing else), else `<root>/runs/<run_id>`
        self.root = Path(root)
        self._base = self.root if flat else self.root / "runs"

    def dir(self, run_id: int) -> Path:
        return self._base / str(int(run_id))

    def dirs(self, run_ids: Iterable[int]) -> dict[int, str]:
        """{run_id: directory as text}, what `runs.checkpoint_dir` stores."""
        return {int(rid): str(self.dir(rid)) for rid in run_ids}

    def delete(self, run_id: int) -> None:
        """Remove a run's directory (its checkpoint): after the run is deleted, or before a fresh start."""
        remove_tree(self.dir(run_id))

    def delete_all(self, run_ids: Iterable[int]) -> None:
        for rid in run_ids:
            self.delete(rid)

    def read(self, run_id: int, names: Iterable[str]) -> dict[str, bytes]:
        """The named files of a run's directory as bytes (to ship a checkpoint elsewhere)."""
        d = self.dir(run_id)
        return {name: (d / name).read_bytes() for name in names}

    def has(self, run_id: int, names: Iterable[str]) -> bool:
        d = self.dir(run_id)
        return all((d / name).is_file() for name in names)

    def write(self, run_id: int, files: Mapping[str, bytes]) -> Path:
        """Write files into a run's directory in the mapping's order, each atomically (tmp + rename),
        so a reader never sees half a file."""
        d = self.dir(run_id)
        d.mkdir(parents=True, exist_ok=True)
        for name, data in files.items():
            tmp = d / (name + ".tmp")
            tmp.write_bytes(data)
            os.replace(tmp, d / name)
        return d
