"""How a trained team's decisions relate to the planner's (docs/model.md, "Where the guidance falls short"):
a learner trained on one tuning team and seed, then its 2000 evaluation trials played by its own networks,
and at every step, from the same belief, each agent's greedy house compared with the planner's. Per step:
the share of agents whose house is the planner's, the planner's value lost by the network's house (the
planner's best value minus its value of the house taken, in the planner's own units, which assume the
teammates play their part of the optimum), and the median gap between the planner's best and second-best
house. A diagnostic for the learner work: it reads the networks, it changes nothing.

    python -m bench.planner_agreement --team mixA --learner guided --seed 100
    python -m bench.planner_agreement --team 4h --learner '{"algorithm": "guided", "guide_fraction": 1.0}'
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable

import numpy as np
import torch

from bench.learner_tuning import TUNING, learner_arg
from core.evaluation import evaluate as ev
from core.learning.config import TrainConfig
from core.learning.inputs import q_values
from core.learning.learner import make_trainer
from core.model import env
from core.potential.planner import planner_values


def agreement(values: Callable[[env.EnvState], np.ndarray], scenario, team, trials: int = 2000) -> dict:
    """Play the evaluation trials with the rational greedy policy on `values` (state -> [B, n, p]) and compare
    every decision with the planner's. Returns the score and, per step, agree / regret / gap."""
    cfg = ev.EvalConfig(trials=trials).validate(scenario)
    params = ev.eval_params(scenario, [team], cfg)
    plan = planner_values(params)
    steps: list[dict] = []

    def q_fn(state: env.EnvState) -> np.ndarray:
        q, v = values(state), plan.values(state.belief, state.t)
        taken = q.argmax(-1)
        top = np.sort(v, axis=-1)
        steps.append({"t": int(state.t), "agree": float((taken == v.argmax(-1)).mean()),
                      "regret": float((top[..., -1] - np.take_along_axis(v, taken[..., None], -1)[..., 0]).mean()),
                      "gap": float(np.median(top[..., -1] - top[..., -2]))})
        return q

    rational = np.full((trials, team.n), np.nan)  # greedy, whatever the team's θ: the decision compared
    res = ev.rollout(params, ev.trial_keys(cfg, 1), ev.learned_policy(q_fn, rational),
                     params.scenario.deadline or params.scenario.horizon)
    mean = {k: float(np.mean([s[k] for s in steps])) for k in ("agree", "regret")}
    return {"score": float(res.score.mean()), "steps": steps, **mean}


def trained_values(team_name: str, learner, seed: int, episodes: int) -> Callable[[env.EnvState], np.ndarray]:
    sc, tm = TUNING[team_name]
    tr = make_trainer([TrainConfig(sc, tm, episodes=episodes, seed=seed, learner=learner).validate()]).run()
    return lambda state: q_values(tr.online, state, 1, tm.n)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m bench.planner_agreement", description=__doc__.split("\n\n")[0])
    ap.add_argument("--team", default="mixA", help=f"one of {', '.join(TUNING)}")
    ap.add_argument("--learner", default="guided", help="a learner's name or a JSON object of its fields")
    ap.add_argument("--seed", type=int, default=100, help="training seed (>= 5: 0-4 are the held-out fig4 seeds)")
    ap.add_argument("--episodes", type=int, default=3000)
    ap.add_argument("--trials", type=int, default=2000)
    a = ap.parse_args(argv)
    torch.set_num_threads(1)
    if a.team not in TUNING:
        print(f"htlab: --team: one of {', '.join(TUNING)}, got {a.team!r}", file=sys.stderr)
        return 2
    if a.seed < 5:
        print(f"htlab: --seed: an integer >= 5 (0-4 are the held-out fig4 seeds), got {a.seed}", file=sys.stderr)
        return 2
    learner = learner_arg(a.learner)
    if learner is None:
        return 2
    sc, tm = TUNING[a.team]
    out = agreement(trained_values(a.team, learner, a.seed, a.episodes), sc, tm, a.trials)
    print(f"{a.team} seed {a.seed}: score {out['score']:.3f}, agrees with the planner on {out['agree']:.3f} of the "
          f"decisions, planner value lost per decision {out['regret']:.4f}")
    for s in out["steps"]:
        print(f"  t={s['t']:2d}  agree {s['agree']:.3f}  regret {s['regret']:.4f}  median gap {s['gap']:.4f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
