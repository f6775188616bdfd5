"""Executors by name: `create_executor("local" | "ray", storage, settings, **options)`.

Each executor is registered by where it lives and imported only when asked for, so `base` never imports
its implementations (no import cycle) and an optional one (`ray`) costs nothing, and needs nothing
installed, until it is used.
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass

from storage import Storage

from ..settings import Settings
from .base import Executor


@dataclass(frozen=True)
class Entry:
    module: str
    attr: str
    needs: str | None = None  # a module of an optional extra of the same name (pip install 'htlab[<needs>]')


EXECUTORS: dict[str, Entry] = {}


def register(name: str, module: str, attr: str, *, needs: str | None = None) -> None:
    EXECUTORS[name] = Entry(module, attr, needs)


register("local", "server.executors.local", "LocalExecutor")
register("ray", "server.executors.ray", "RayExecutor", needs="ray")


def create_executor(name: str, storage: Storage, settings: Settings, **options) -> Executor:
    entry = EXECUTORS.get(name)
    if entry is None:
        raise ValueError(f"executor: must be one of {', '.join(EXECUTORS)}, got {name!r}")
    try:
        cls = getattr(importlib.import_module(entry.module), entry.attr)
    except ModuleNotFoundError as e:
        if entry.needs and e.name == entry.needs:
            raise RuntimeError(f"executor {name!r} needs {entry.needs.capitalize()}: "
                               f"pip install 'htlab[{entry.needs}]'") from None
        raise
    return cls(storage, settings, **options)
