"""Every bound the API documents and enforces, taken from the core, never written again here.

core.spec.specs' tables (agent, team, scenario, transition, observation, comm) are the ones its
validators check; LearnerParams', EvalConfig's and TrainConfig's are read off their validators
(core.spec.bounds.trace_bounds), so a range changed in core/learning/learner.py or core/evaluation/evaluate.py moves
the OpenAPI document and GET /api/presets `limits` with it. The server's own work caps
(episodes per run, study seeds) are the only additions, and they only tighten a core bound.
"""

from __future__ import annotations

import dataclasses

from core.evaluation.evaluate import EvalConfig
from core.experiments import sweep
from core.learning.config import REWARDS, LearnerParams, TrainConfig
from core.spec.bounds import Bound, trace_bounds
from core.spec.specs import BOUNDS as SPEC_BOUNDS
from core.spec.specs import HORIZON_MAX, AgentSpec, ScenarioSpec, TeamSpec

MAX_EPISODES = 100_000  # a server cap on one run's episodes (core allows more: bench and CLI runs)
MAX_STUDY_SEEDS = 10  # seeds per variant of a study request (each is a run trained on this machine)


def _capped(b: Bound, hi: float) -> Bound:
    return dataclasses.replace(b, hi=min(b.hi, hi) if b.hi is not None else hi)


LEARNER_BOUNDS = trace_bounds(LearnerParams, prefix="learner")
# sudden_event and deadline are at most the scenario's horizon: traced with the longest one
EVAL_BOUNDS = trace_bounds(EvalConfig, lambda e: e.validate(ScenarioSpec(horizon=HORIZON_MAX)), prefix="evaluation")
_train = trace_bounds(TrainConfig, prefix="config", base=TrainConfig(ScenarioSpec(), TeamSpec((AgentSpec(),))))
CONFIG_BOUNDS = {
    "episodes": _capped(_train["episodes"], MAX_EPISODES),
    "seed": _train["seed"],
    "reward": Bound("choice", choices=REWARDS),  # TrainConfig checks it with its own `in REWARDS`
}

BOUNDS: dict[str, dict[str, Bound]] = {**SPEC_BOUNDS, "learner": LEARNER_BOUNDS, "evaluation": EVAL_BOUNDS,
                                       "config": CONFIG_BOUNDS}


def limits() -> dict:
    """GET /api/presets `limits`: the [lo, hi] pairs the composer draws its inputs with (the keys it has
    always read, and more), and `bounds`, every field's Bound as JSON."""
    sc, cfg = BOUNDS["scenario"], BOUNDS["config"]
    pairs = {
        "episodes": cfg["episodes"].pair(), "trials": BOUNDS["evaluation"]["trials"].pair(),
        "capability": BOUNDS["agent"]["fire"].pair(), "agents": BOUNDS["team"]["agents"].pair(),
        "houses": sc["houses"].pair(), "horizon": sc["horizon"].pair(), "levels": sc["levels"].pair(),
        "auxiliary": sc["auxiliary"].pair(), "seeds": [1, MAX_STUDY_SEEDS],
        "num_envs": BOUNDS["learner"]["num_envs"].pair(),
        # a sweep job: values per varied field, and fields varied (two make a grid); core/experiments/sweep.py's bounds
        "sweep_values": sweep.SWEEP_BOUNDS["values"].pair(), "sweep_fields": sweep.SWEEP_BOUNDS["vary"].pair(),
    }
    return {**pairs, "bounds": {sec: {k: b.as_dict() for k, b in table.items()} for sec, table in BOUNDS.items()}}
