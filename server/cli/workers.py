"""`--workers N` of the commands that run a plan on this machine (reproduce, sweep): N local worker
processes (server/executors/processes.py), or, with 1, this process."""

from __future__ import annotations

import argparse

from core.experiments import pipeline

from ..executors.processes import default_workers, run_plans


def workers_arg(v: str) -> int:
    try:
        n = int(v)
    except ValueError:
        n = 0
    if n < 1:
        raise argparse.ArgumentTypeError(f"must be an integer >= 1, got {v!r}")
    return n


def add_workers(p: argparse.ArgumentParser, what: str = "") -> None:
    p.add_argument("--workers", type=workers_arg, default=None,
                   help=f"worker processes{what} (default: one per CPU, here {default_workers()}); "
                        "1 trains in this process; every count gives the same numbers")


def workers(value: int | None) -> int:
    return value or default_workers()


def run(plans: list[pipeline.Plan], n: int, progress=None, pieces: list | None = None,
        one=pipeline.run, on_done=None) -> list[dict]:
    """Each plan's results: on n worker processes (every plan's pieces sharing them), or with n = 1 in this
    process by `one(plan, progress)`, plan after plan, the progress counted over all of them.
    `on_done(i, results)` hears finished runs of plan i: after each piece on processes, else after each plan."""
    if n > 1:
        return run_plans(plans, n, progress, pieces_out=pieces, on_done=on_done)
    total, before, out = sum(p.total_episodes for p in plans), 0, []
    for p in plans:
        out.append(one(p, None if progress is None else
                       lambda done, _t, before=before: progress(before + done, total)))
        if on_done is not None:
            on_done(len(out) - 1, out[-1])
        before += p.total_episodes
    return out
