"""Can the study's question be asked? The reference: a centralised full-information policy on its scenario.

A study may only use a scenario that a planner seeing the true state and assigning every agent completes
in at least REFERENCE_MIN of the trials, by the deadline, both in the training view (what the learners are
trained on: auxiliary houses held at 0, the scenario's own start, no sudden event) and in the evaluation
view (the study's protocol). The planner is core.potential.exact's exact optimum where it fits the solver's
budget, else core.potential.heuristic's look-ahead, labelled so (a full-information policy, no bound). The
evaluation view is the `optimum` baseline of core.evaluation.evaluate on the very trials every variant plays; the
training view runs the same policy on the same trial keys without the protocol's options.
"""

from __future__ import annotations

from dataclasses import replace

from core import stats
from core.evaluation.evaluate import OPTIMUM, EvalConfig, TrialResults, evaluate_baselines, rollout
from core.model import env, rng
from core.potential import exact as potential
from core.spec.specs import ScenarioSpec, TeamSpec

REFERENCE_MIN = 0.8  # issue 13: completed in at least 80% of trials, in training and in evaluation
_MEMO: dict[tuple, dict] = {}
_MEMO_MAX = 64


def _view(res: TrialResults, method: str) -> dict:
    done = ~res.failed
    w = stats.proportion(done)
    return {"policy": OPTIMUM if method == "exact" else "heuristic", "method": method,
            "completion_rate": float(done.mean()), "completion_ci95": [w.lo, w.hi], "score": float(res.score.mean()),
            "completion_score": float(res.completion_score.mean()), "trials": int(len(done))}


def reference(scenario: ScenarioSpec, team: TeamSpec, ec: EvalConfig) -> dict:
    """{"train": view, "eval": view} of the centralised full-information policy for `team` (only its
    capabilities matter: the planner reads the true state, never a belief)."""
    cfg = ec.validate(scenario)
    key = (scenario, tuple(a.capabilities for a in team.agents), cfg)
    if key in _MEMO:
        return _MEMO[key]
    ev = evaluate_baselines(scenario, team, replace(cfg, baselines=(OPTIMUM,)))[OPTIMUM]
    params = env.make_params(scenario, [team], cfg.trials)  # the training view
    policy = potential.optimum_policy(params)
    tr = rollout(params, rng.seed_keys(cfg.seed, cfg.trials), policy, scenario.horizon)
    out = {"train": _view(tr, "exact" if isinstance(policy, potential.OptimalPolicy) else "heuristic"),
           "eval": _view(ev, ev.potential["method"])}
    if len(_MEMO) >= _MEMO_MAX:
        _MEMO.pop(next(iter(_MEMO)))
    _MEMO[key] = out
    return out


def meets(ref: dict, minimum: float = REFERENCE_MIN) -> bool:
    return min(ref["train"]["completion_rate"], ref["eval"]["completion_rate"]) >= minimum


def study_reference(scenario: ScenarioSpec, teams: dict[str, TeamSpec], ec: EvalConfig) -> dict:
    """The reference of a study: every distinct set of capabilities among its variants (`teams`: label ->
    team) is checked; the study's `train` / `eval` are those of the team the reference completes least
    often (the criterion must hold for every team), named in `variant`, with `meets` and every team's rates."""
    refs: dict[str, dict] = {}
    seen: set[tuple] = set()
    for label, team in teams.items():
        caps = tuple(a.capabilities for a in team.agents)
        if caps not in seen:
            seen.add(caps)
            refs[label] = reference(scenario, team, ec)
    worst = min(refs, key=lambda k: min(refs[k]["train"]["completion_rate"], refs[k]["eval"]["completion_rate"]))
    return {**refs[worst], "variant": worst, "criterion": REFERENCE_MIN, "meets": meets(refs[worst]),
            "teams": {k: {"train": r["train"]["completion_rate"], "eval": r["eval"]["completion_rate"]}
                      for k, r in refs.items()}}
