"""What a team could reach before any training: its potential and its planner's score over a few hundred
evaluation trials (the composer's live estimate; issue 22).

`estimate(scenario, team)` runs random, the optimum and the planner on the same `trials` trials of the
evaluation protocol (core.evaluation.evaluate) and returns the potential (the exact value from b0, or the
look-ahead heuristic's mean beyond the solver's budget, labelled so; it knows the state) and the planner's
score with its 95% interval (each agent alone from its own belief; it knows the model, never the state).
`live(scenario, team)` says whether that takes about a second of one core (at most LIVE_WORK of the exact
solver's work, which covers 3 houses x 3 agents with every capability distinct); beyond it, run it as a job.
Measured costs: docs/performance.md, "The planner".
"""

from __future__ import annotations

import time
from dataclasses import replace

from core.evaluation.evaluate import OPTIMUM, PLANNER, EvalConfig, eval_params, evaluate_baselines, report
from core.potential import exact
from core.spec.specs import ScenarioSpec, TeamSpec

TRIALS = 300  # the live estimate's trials: the planner's mean to about +-0.1 (its std is about 1.1 on fig4)
LIVE_WORK = 6e7  # states x contractions x horizon: fig4-nh1 (3 houses, 3 distinct agents, h 30) is 2.9e7
ESTIMATE_BASELINES = ("random", OPTIMUM, PLANNER)


def live(scenario: ScenarioSpec, team: TeamSpec, cfg: EvalConfig | None = None) -> bool:
    """Whether `estimate` takes about a second of one core: the exact solver's work at most LIVE_WORK."""
    ec = (cfg or EvalConfig()).validate(scenario)
    pb = exact.Problem(eval_params(scenario, [team], replace(ec, trials=1)))
    return pb.fits() and pb.states * pb.contractions * pb.scenario.horizon <= LIVE_WORK


def estimate(scenario: ScenarioSpec, team: TeamSpec, trials: int = TRIALS, cfg: EvalConfig | None = None) -> dict:
    """{"trials", "live", "potential": {value, method, knows, simulated: {mean, ci95}}, "planner": {mean, ci95,
    std, failure_rate, method, knows, potential_fraction}, "random": {mean, ci95}, "seconds", "cpu_seconds"}:
    the team's potential and its planner's score over `trials` trials of the protocol `cfg` (default the
    standard evaluation: random start, seed 20 000), random and the optimum on the same trials."""
    t0, c0 = time.perf_counter(), time.process_time()
    ec = replace((cfg or EvalConfig()), trials=trials, baselines=ESTIMATE_BASELINES).validate(scenario)
    base = evaluate_baselines(scenario, team, ec)
    r = report(base[PLANNER], base)
    pot, plan, opt, rnd = r["potential"], r["baselines"][PLANNER], r["baselines"][OPTIMUM], r["baselines"]["random"]
    return {
        "trials": ec.trials, "live": live(scenario, team, ec),
        "potential": {"value": pot["value"], "method": pot["method"], "knows": pot["knows"],
                      "simulated": {"mean": opt["mean"], "ci95": opt["ci95"]}},
        "planner": {"mean": plan["mean"], "ci95": plan["ci95"], "std": plan["std"],
                    "failure_rate": plan["failure_rate"], "method": r["planner"]["method"],
                    "knows": r["planner"]["knows"], "potential_fraction": plan["potential_fraction"]},
        "random": {"mean": rnd["mean"], "ci95": rnd["ci95"]},
        "seconds": time.perf_counter() - t0, "cpu_seconds": time.process_time() - c0,
    }
