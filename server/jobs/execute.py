"""Dispatch a claimed job to the code of its kind, and a piece of one to the code of its spec."""

from __future__ import annotations

from . import run_evaluate, run_potential, run_search, run_study, run_sweep, run_train
from .context import JobContext
from .units import run_units

RUNNERS = {"train": run_train.run, "evaluate": run_evaluate.run, "study": run_study.run, "sweep": run_sweep.run,
           "search": run_search.run, "potential": run_potential.run}
FARMED = ("study", "sweep", "search")  # kinds whose work an executor may cut into pieces (units=, potentials=)


def execute(ctx: JobContext, units=None, potentials=None) -> dict:
    """Run the job to the end; returns its result dict. Raises Cancelled / Interrupted when stopped.
    `units(ctx)` and `potentials(space, comps, on_progress, check_stop)` let an executor run a study,
    sweep or search job's units and a search's stage one elsewhere (default: in this process)."""
    kind = ctx.job["kind"]
    if kind not in RUNNERS:
        raise ValueError(f"kind: unknown job kind {kind!r}")
    kw = {}
    if units is not None and kind in FARMED:
        kw["units"] = units
    if potentials is not None and kind == "search":
        kw["potentials"] = potentials
    return RUNNERS[kind](ctx, **kw)


def execute_piece(ctx) -> dict:
    """One piece of a job (server/jobs/piece_context.py): its units trained and evaluated as a job's are, or
    its compositions' potentials solved. Returns what the coordinator reads back from the piece."""
    spec = ctx.spec
    if "potentials" in spec:
        return {"values": run_search.solve_piece(ctx)}
    run_units(ctx)  # the evaluations are in storage, where the coordinator reads them
    return {}
