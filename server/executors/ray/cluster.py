"""Connecting to Ray, and how many runs one task stacks."""

from __future__ import annotations

import math
import os
import socket

import ray

from ..outcome import one_line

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


# The stacking curve (`htlab bench`, docs/performance.md "Stacking curve"): time of one training round of
# s runs stacked in one Trainer on one core, as a multiple of one run's round (teams of 4 agents, 8 houses).
# Per run it falls from 1 (alone) to about 0.4 (64 stacked), nearly flat from 16 on. Measured after issue
# 16's fused learner step: `htlab bench --quick`, median of 2 runs (docs/performance.md, "Fused step").
STACKING_CURVE: dict[int, float] = {1: 1.0, 4: 2.0, 16: 5.9, 64: 25.5}
MAX_STACK = max(STACKING_CURVE)  # auto never stacks more runs than this in one task (memory: ~50 MB a run)
NEAR_BEST = 1.05  # sizes within 5% of the best estimate count as equal; the smallest (most tasks) wins


def stack_cost(s: int, curve: dict[int, float] | None = None) -> float:
    """Round time of s stacked runs / one run's: the curve interpolated log-log between its points,
    linear (a flat per-run cost) beyond the last."""
    curve = curve or STACKING_CURVE
    pts = sorted(curve.items())
    if s <= pts[0][0]:
        return pts[0][1] * s / pts[0][0]
    for (s0, c0), (s1, c1) in zip(pts, pts[1:], strict=False):
        if s <= s1:
            return c0 * math.exp(math.log(c1 / c0) * math.log(s / s0) / math.log(s1 / s0))
    s_last, c_last = pts[-1]
    return c_last * s / s_last


def auto_runs_per_task(runs: int, cpus: float, curve: dict[int, float] | None = None) -> int:
    """How many of a job's `runs` (all its units' runs together) one Ray task stacks, from the stacking curve:
    the size s that minimises the job's estimated wall time, waves(s) x stack_cost(s), where the job's
    ceil(runs / s) tasks run ceil(tasks / cpus) waves deep on the cluster's CPUs, one task per CPU. So
    with at least as many CPUs as runs every run is its own task (stacking would only lengthen the one
    wave); with more runs than CPUs, about one stack per CPU (cpus stacks of runs / cpus), as big as the
    curve keeps cheaper than running waves of smaller ones, up to MAX_STACK."""
    runs, n_cpu = max(1, int(runs)), max(1, int(cpus))
    best = {}
    for s in range(1, min(runs, MAX_STACK) + 1):
        waves = math.ceil(math.ceil(runs / s) / n_cpu)
        best[s] = waves * stack_cost(s, curve)
    low = min(best.values())
    return min(s for s, v in best.items() if v <= low * NEAR_BEST)


def task_size(unit_sizes: list[int], cpus: float, runs_per_task: int | None = None) -> int:
    """Runs per task for a job whose units have these many runs: `runs_per_task` if set, else
    `auto_runs_per_task` of all the job's runs (the units share the cluster). Each unit is then cut into
    tasks of at most this many runs (a task stacks runs of one unit only)."""
    return runs_per_task or auto_runs_per_task(sum(unit_sizes), cpus)


def cluster_cpus() -> float:
    try:
        return float(ray.cluster_resources().get("CPU", 1.0))
    except Exception:
        return 1.0
