"""Where jobs run: `local` worker processes (default); `ray` (server/executors/ray.py) for clusters."""

from .base import EXECUTORS, Executor, create_executor

__all__ = ["EXECUTORS", "Executor", "create_executor"]
