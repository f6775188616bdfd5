"""`htlab bench` end to end: every section of bench.suite, then bench.curves' stacking curve and
scaling table, in one dict (the JSON `--json` prints and `--html` draws)."""

from __future__ import annotations

from collections.abc import Callable

from bench import curves, suite
from bench import planner as planner_bench


def run(size: str = "full", progress: Callable[[str], None] | None = None, threads: int = 1) -> dict:
    sz = suite.SIZES[size]
    say = progress or (lambda _msg: None)
    out: dict = {}
    say("rollout")
    out["rollout"] = suite.rollout(sz, threads)
    say("training")
    out["training"], trainer = suite.training(sz)
    say("evaluation")
    out["evaluation_2000_s"] = suite.evaluation(sz, trainer)
    say("sweep")
    out["sweep"] = suite.sweep(sz)
    say("potential")
    out["potential"] = suite.potential(sz)
    say("planner")
    out["planner"] = planner_bench.run(sz.eval_trials)
    say("stacking curve and scaling table")
    out.update(curves.run(size))
    out["machine"] = {**suite.machine(), "bench_size": size}
    return out
