"""Connecting to Ray, and how many runs one task stacks (the stacking curve: server/executors/sizing.py)."""

from __future__ import annotations

import os
import socket

import ray

from ..outcome import one_line
from ..sizing import STACKING_CURVE, auto_runs_per_task, stack_cost, task_size  # noqa: F401  (re-exported)

RUNS_PER_TASK_ENV = "HTLAB_RAY_RUNS_PER_TASK"
LOCAL_INSTANCE = {"num_cpus": 2, "include_dashboard": False, "object_store_memory": 200 * 1024**2}


def connect(address: str | None = None) -> bool:
    """Connect this process to Ray. Returns whether it called `ray.init` (then it should shut Ray down)."""
    if ray.is_initialized():
        return False
    if address:
        reachable(address)
    try:
        if address:
            ray.init(address=address, namespace="htlab")
        else:
            # "local": a new instance even if another one on this machine left its address behind
            ray.init(address="local", namespace="htlab", **LOCAL_INSTANCE)
    except Exception as e:
        where = f"the Ray cluster at {address}" if address else "a local Ray instance"
        raise RuntimeError(f"ray: cannot connect to {where}: {one_line(e)}") from None
    return True


def reachable(address: str, timeout: float = 5.0) -> None:
    """Fail in seconds, not minutes (ray.init retries a dead address for a long time): HOST:PORT and
    ray://HOST:PORT must accept a TCP connection. `auto` and other forms are left to Ray."""
    hostport = address.removeprefix("ray://")
    host, sep, port = hostport.rpartition(":")
    if not sep or not port.isdigit() or address == "auto":
        return
    try:
        socket.create_connection((host.strip("[]"), int(port)), timeout=timeout).close()
    except OSError as e:
        raise RuntimeError(f"ray: cannot reach the Ray cluster at {address}: {e.strerror or e}") from None


def runs_per_task_option(value: int | str | None = None) -> int | None:
    """How many runs a task stacks: an integer >= 1, or None for `auto` (the default; HTLAB_RAY_RUNS_PER_TASK)."""
    v = value if value is not None else (os.environ.get(RUNS_PER_TASK_ENV) or "auto")
    if v == "auto":
        return None
    try:
        n = int(v)
    except (TypeError, ValueError):
        n = 0
    if n < 1:
        raise ValueError(f"runs_per_task ({RUNS_PER_TASK_ENV}): must be an integer >= 1 or auto, got {v!r}")
    return n


def cluster_cpus() -> float:
    try:
        return float(ray.cluster_resources().get("CPU", 1.0))
    except Exception:
        return 1.0
