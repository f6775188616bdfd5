"""Dispatch a claimed job to the code of its kind."""

from __future__ import annotations

from . import run_evaluate, run_potential, run_search, run_study, run_sweep, run_train
from .context import JobContext

RUNNERS = {"train": run_train.run, "evaluate": run_evaluate.run, "study": run_study.run, "sweep": run_sweep.run,
           "search": run_search.run, "potential": run_potential.run}


def execute(ctx: JobContext) -> dict:
    """Run the job to the end; returns its result dict. Raises Cancelled / Interrupted when stopped."""
    kind = ctx.job["kind"]
    if kind not in RUNNERS:
        raise ValueError(f"kind: unknown job kind {kind!r}")
    return RUNNERS[kind](ctx)
