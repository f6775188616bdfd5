"""A `train` job: one run (or, from a config list, several stacked), evaluated after training if asked."""

from __future__ import annotations

from .context import JobContext
from .units import run_units


def run(ctx: JobContext, units=run_units) -> dict:
    eval_ids = units(ctx)  # the ray executor passes its own: the units run as Ray tasks
    return {"eval_ids": {str(k): v for k, v in eval_ids.items()}} if eval_ids else {}
