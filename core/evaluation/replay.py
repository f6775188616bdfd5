"""One evaluation trial, step by step: what the replay view and `render_mode="ansi"` show.

`replay()` runs trial N of an evaluation (the key `core.evaluation.evaluate.trial_keys` gives it, so the
same trial as in the batched evaluation, with the same initial state and draws) under one policy
and records, from the initial state to the horizon: the true level of every house and demand,
where each agent went, each agent's belief, the messages each agent heard (intact, corrupted,
lost, with what they said), the rewards and completion. The messages are recomputed from the
step's own keys with the env's own functions, so they are the very messages the beliefs used.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from core.evaluation.evaluate import (
    OPTIMUM,
    PLANNER,
    EvalConfig,
    Policy,
    baseline_policy,
    eval_params,
    learned_policy,
    planner_policy,
    trial_keys,
)
from core.model import env, rng
from core.model.tables import CORRUPTED, INTACT
from core.potential import planner as planner_mod
from core.spec.specs import ScenarioSpec, SpecError, TeamSpec, _choice, _int

OUTCOMES = {INTACT: "intact", CORRUPTED: "corrupted"}
REPLAY_POLICIES = ("team", "random", "stay", "worst", OPTIMUM, PLANNER)
# what a policy knows, where it is shown: the potential sees the state, the planner only its own belief
KNOWS = {OPTIMUM: planner_mod.POTENTIAL_KNOWS, PLANNER: planner_mod.KNOWS}


@dataclass(frozen=True)
class ReplaySetup:
    """A single-trial batch: params for one team, the trial's key, and a policy on that batch."""

    params: env.EnvParams
    keys: np.ndarray
    policy: Policy
    trial: int
    policy_name: str


def setup(scenario: ScenarioSpec, team: TeamSpec, cfg: EvalConfig, trial: int, policy: str,
          net=None) -> ReplaySetup:
    """`policy` is one of REPLAY_POLICIES; `net` (a StackedMLP of this one team) is needed for "team"."""
    cfg = cfg.validate(scenario)
    trial = _int("trial", trial, 0, cfg.trials - 1)
    policy = _choice("policy", policy, REPLAY_POLICIES)
    one = EvalConfig(**{**cfg.__dict__, "trials": 1})
    params = eval_params(scenario, [team], one)
    keys = trial_keys(cfg, 1)[trial: trial + 1]
    if policy == "team":
        if net is None:
            raise SpecError("policy", "'team' needs the run's trained networks")
        from core.learning.inputs import q_values

        theta = np.array([[np.nan if a.theta is None else a.theta for a in team.agents]])
        pol = learned_policy(lambda b: q_values(net, b, 1, team.n), theta)
    elif policy == "optimum":
        from core.potential import (
            exact as potential,  # the centralised optimum (or its labelled heuristic) on the true state
        )

        pol = potential.optimum_policy(params)
    elif policy == PLANNER:  # each agent from its own belief (exact QMDP, or the heuristic beyond the budget)
        pol = planner_policy(params, [team])[0]
    else:
        pol = baseline_policy(policy, params)
    return ReplaySetup(params, keys, pol, trial, policy)


def _messages(info: env.StepInfo, keys: np.ndarray, params: env.EnvParams, actions: np.ndarray) -> list[list[dict]]:
    """messages[i]: what agent i heard from each teammate this step."""
    n = params.n
    outcome = env.link_outcomes(rng.uniform(keys, env.S_COMM, (n, n)), params).reshape(n, n)
    _, heard_obs = env.communicate(info.obs, keys, params)
    out = []
    for i in range(n):
        row = []
        for j in range(n):
            if j == i or not params.adj[i, j]:
                continue
            o = int(outcome[i, j])
            said = OUTCOMES.get(o)
            row.append({"from": j, "outcome": said or "lost", "house": int(actions[j]) if said else None,
                        "observation": heard_obs[0, i, j].tolist() if said else None})
        out.append(row)
    return out


def _round(a: np.ndarray, digits: int = 4) -> list:
    return np.round(a, digits).tolist()


def replay(s: ReplaySetup) -> dict:
    """{"trial", "policy", "houses", "auxiliary", "demands", "levels", "agents", "horizon", "steps": [...]}.

    steps[0] is the initial state (no positions, messages or rewards); steps[t] for t >= 1 the
    state after step t: levels [p][D], positions [n], beliefs [n][p][D][L], observations [n][D],
    messages [n][...], rewards {"system", "belief": [n]}, score so far (discounted), complete."""
    p = s.params
    sc = p.scenario
    state = env.reset(s.keys, p)
    steps = [{"t": 0, "levels": state.levels[0].tolist(), "positions": None, "beliefs": _round(state.belief[0]),
              "observations": None, "messages": None, "rewards": None, "score": 0.0, "complete": False}]
    score = 0.0
    for t in range(sc.horizon):
        keys = env.step_keys(state)
        actions = s.policy(state, t)
        state, info = env.step(state, actions, p)
        score += sc.discount**t * float(info.system_reward[0])
        steps.append({
            "t": t + 1, "levels": state.levels[0].tolist(), "positions": actions[0].tolist(),
            "beliefs": _round(state.belief[0]), "observations": info.obs[0].tolist(),
            "messages": _messages(info, keys, p, actions[0]),
            "rewards": {"system": float(info.system_reward[0]), "belief": info.belief_reward[0].tolist()},
            "score": score, "complete": bool(state.completion[0] >= 0),
        })
    comp = int(state.completion[0])
    deadline = sc.deadline or sc.horizon
    return {"trial": s.trial, "policy": s.policy_name, "knows": KNOWS.get(s.policy_name), "houses": sc.houses,
            "auxiliary": sc.auxiliary,
            "demands": sc.demands, "levels": sc.levels, "agents": p.n, "horizon": sc.horizon,
            "score": score, "completion_step": comp if comp >= 0 else None,
            "failed": bool(comp < 0 or comp > deadline), "steps": steps}
