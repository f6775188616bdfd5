"""A search's stage one on Ray: the compositions' potentials and planners computed as Ray tasks, not in the
driver (issue 23), a few tasks per CPU of the cluster (solves differ in cost: more tasks than CPUs balance them).

`solve(driver, space, comps, on_progress, check_stop)` is what `server.jobs.run_search.run` calls for its
`potentials`: it returns the potential and planner of each composition, in order, as `core.experiments.search`
computes them in one process (the same code in the task: `Scorer`). While the tasks run the driver keeps the job's
heartbeat, and a cancel or a shutdown cancels them (`ray.cancel`) and stops the job as for its shares; a
task whose worker or node is lost is submitted again (up to the executor's task_retries), one whose code
raises fails the job with that error.
"""

from __future__ import annotations

import contextlib
import math
import time
from typing import TYPE_CHECKING

import ray

from core.experiments import pipeline

from ...jobs import Cancelled, Interrupted
from .cluster import cluster_cpus
from .tasks import nicer_than_the_server, task_error

if TYPE_CHECKING:
    from .driver import JobDriver

TASKS_PER_CPU = 4


def solve_chunk(space: dict, comps: list, nice: int) -> list[dict]:
    """One task: the potential and planner of each composition (core.experiments.search.Scorer), on one
    thread."""
    import torch

    from core.experiments import search
    from core.experiments.search_space import SearchSpace

    torch.set_num_threads(1)
    nicer_than_the_server(nice)
    score = search.Scorer(SearchSpace.from_dict(space))
    return [score(tuple(tuple(a) for a in c)) for c in comps]


_task = ray.remote(num_cpus=1, max_retries=0)(solve_chunk)


def solve(driver: JobDriver, space, comps: list, on_progress=None, check_stop=None) -> list[dict]:
    n = max(1, math.ceil(len(comps) / (TASKS_PER_CPU * max(1, int(cluster_cpus())))))
    chunks = [comps[sl] for sl in pipeline.stacks(len(comps), n)]
    spec = space.to_dict()
    out: list[list[dict] | None] = [None] * len(chunks)
    tries = [0] * len(chunks)
    refs = {}

    def submit(i: int) -> None:
        name = f"htlab-job{driver.jid}-stage-one-{i}"
        chunk = [list(map(list, c)) for c in chunks[i]]
        refs[_task.options(name=name).remote(spec, chunk, driver.settings.worker_nice)] = i

    for i in range(len(chunks)):
        submit(i)
    last = time.monotonic()
    try:
        while refs:
            ready, _ = ray.wait(list(refs), num_returns=1, timeout=driver.ex.tick)
            for ref in ready:
                i = refs.pop(ref)
                try:
                    out[i] = ray.get(ref)
                except ray.exceptions.RayTaskError as e:
                    raise task_error(e) from None
                except ray.exceptions.RayError:
                    if tries[i] >= driver.ex.task_retries:
                        raise
                    tries[i] += 1
                    submit(i)
            if ready and on_progress is not None:
                on_progress(sum(len(chunks[i]) for i, r in enumerate(out) if r is not None), len(comps))
            if driver.ex.stopping.is_set():
                raise Interrupted("server shutting down")
            if time.monotonic() - last >= driver.settings.heartbeat_every:
                last = time.monotonic()
                if driver.storage.heartbeat(driver.jid, driver.attempt):
                    raise Cancelled("cancelled")
            if check_stop is not None:
                check_stop()
    finally:
        for ref in refs:  # stopped, failed, or lost for good: nothing keeps solving for this job
            with contextlib.suppress(Exception):
                ray.cancel(ref, force=True)
    return [v for chunk in out for v in chunk]
