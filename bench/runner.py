"""`htlab bench` end to end: every section of bench.suite, then bench.curves' stacking curve and
scaling table, in one dict (the JSON `--json` prints and `--html` draws); the server's sections
(bench.server_bench: load, fig4a) only when asked for (`--only`)."""

from __future__ import annotations

from collections.abc import Callable

from bench import curves, learner_cost, suite
from bench import planner as planner_bench

# the default: one process, a few minutes
CORE = ("rollout", "training", "sweep", "potential", "planner", "learners", "curves")
SERVER = ("load", "fig4a")  # each starts its own htlab serve and takes minutes: opt-in
SECTIONS = CORE + SERVER


def run(size: str = "full", progress: Callable[[str], None] | None = None, threads: int = 1,
        only: tuple[str, ...] = CORE) -> dict:
    sz = suite.SIZES[size]
    say = progress or (lambda _msg: None)
    out: dict = {}
    if "rollout" in only:
        say("rollout")
        out["rollout"] = suite.rollout(sz, threads)
    if "training" in only:
        say("training")
        out["training"], trainer = suite.training(sz)
        say("evaluation")
        out["evaluation_2000_s"] = suite.evaluation(sz, trainer)
    if "sweep" in only:
        say("sweep")
        out["sweep"] = suite.sweep(sz)
    if "potential" in only:
        say("potential")
        out["potential"] = suite.potential(sz)
    if "planner" in only:
        say("planner")
        out["planner"] = planner_bench.run(sz.eval_trials)
    if "learners" in only:
        say("learners: CPU per episode of each named learner")
        out["learners"] = learner_cost.run(sz.learner_cost_episodes)
    if "curves" in only:
        say("stacking curve and scaling table")
        out.update(curves.run(size))
    if "load" in only or "fig4a" in only:
        from bench import server_bench

        if "load" in only:
            say("load: 50 clients for 40 s while a study keeps every worker busy")
            out["load"] = server_bench.load(**({"clients": 5, "seconds": 5.0} if size == "tiny" else {}))
        if "fig4a" in only:
            say("fig4a: htlab reproduce, then the same study through the server")
            out["fig4a"] = server_bench.fig4a(quick=size != "full")
    out["machine"] = {**suite.machine(), "bench_size": size, "sections": list(only)}
    return out
