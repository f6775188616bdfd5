"""Where jobs run: `local` worker processes (default); `ray` (server/executors/ray/) for clusters.
Executors are created by name through the registry (registry.py)."""

from .base import Executor
from .registry import EXECUTORS, create_executor, register

__all__ = ["EXECUTORS", "Executor", "create_executor", "register"]
