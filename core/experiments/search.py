"""Design search over team compositions (issue 14, item 2): rank by potential, then train a few.

Stage one (core.experiments.search_rank) ranks every admissible composition of a
core.experiments.search_space.SearchSpace by its potential (core.potential.exact: the exact centralised
full-information optimum under the evaluation protocol; beyond the solver's budget
core.potential.heuristic's look-ahead, labelled "heuristic", its mean over `potential_trials` simulated
trials). The potential reads the true state, so it depends on fire and rescue only: compositions that
differ in sensing, comm or decision fields share it. Where the space has more than `enumerate_max`
compositions, Optuna samples it (ask/tell; TPE, or NSGA-II on potential vs cost for the objective
"score_cost"), each sample made canonical.

Stage one also scores every composition by its planner (core.potential.planner: each agent alone from its
own belief, QMDP on the optimum's Q-values; beyond the budget the look-ahead from its belief, labelled
"heuristic"), its mean over `planner_trials` evaluation trials, no training: what the team could reach
with its own information. It depends on every attribute (sensing and comm shape the beliefs), so it is
memoised per composition. The rows carry both ranks; stage two's candidates are still the potential's.

Stage two trains the top `top` and `random` others (a check of whether the potential predicts the
learned score) with synchronous successive halving: rung r trains its candidates' seeds stacked
at (seeds, episodes) of SearchSpace.rung_budgets, and the best 1/eta by learned score go on.
Optuna holds the bookkeeping (a trial per candidate, its learned score reported per rung,
pruned or complete); its pruner is `HalvingPruner`, not optuna's SuccessiveHalvingPruner: that one
is asynchronous (a trial is judged against those that reported before it), so when a rung's
results arrive together its promotions depend on their order. Training is a callback, so the
CLI trains in-process (`local_trainer`, core.experiments.pipeline) and a job through its units.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from core import stats
from core.evaluation.evaluate import TrialResults
from core.evaluation.evaluate import summarize as trial_summary
from core.experiments.search_rank import (  # stage one, re-exported: search.stage_one is the search's entry
    EVAL_BASELINES,
    Planners,
    Potentials,
    ProgressFn,
    Scorer,
    SolveFn,
    _num,
    eval_config,
    planner_ranks,
    potential_key,
    sample,
    stage_one,
)
from core.experiments.search_space import Comp, SearchSpace, label
from core.spec.specs import ATTRIBUTES

# (rung, seeds, episodes, compositions) -> {composition: [TrialResults of each seed]}
TrainFn = Callable[[int, int, int, list[Comp]], dict[Comp, list[TrialResults]]]


def pareto(points: list[tuple[float, ...]], senses: tuple[int, ...]) -> list[bool]:
    """Which points no other dominates; senses: +1 maximise, -1 minimise each coordinate."""
    p = np.asarray(points, dtype=float).reshape(len(points), len(senses)) * np.asarray(senses, dtype=float)
    out = []
    for i in range(len(p)):
        dominated = np.all(p >= p[i], axis=1) & np.any(p > p[i], axis=1)
        out.append(not bool(dominated.any()))
    return out


def select(space: SearchSpace, rows: list[dict]) -> list[tuple[Comp, str]]:
    """The candidates of stage two: the top `top` (by potential; for "score_cost" the potential-vs-cost
    front first) and `random` others drawn uniformly with the space's seed."""
    order = list(range(len(rows)))
    if space.objective == "score_cost":
        front = pareto([(r["potential"], r["cost"]) for r in rows], (1, -1))
        order.sort(key=lambda i: (not front[i], i))
    top = order[: space.top]
    rest = sorted(set(range(len(rows))) - set(top))
    rng = np.random.default_rng(space.seed)
    extra = sorted(rng.choice(rest, size=min(space.random, len(rest)), replace=False).tolist()) if rest else []
    return [(rows[i]["composition"], "top") for i in top] + [(rows[i]["composition"], "random") for i in extra]


# ---------------------------------------------------------------------------------------------- stage two
def _halving_pruner(eta: int):
    import optuna

    class HalvingPruner(optuna.pruners.BasePruner):
        """Synchronous successive halving: called once every trial of a rung has reported its value at
        that step, it keeps the best max(1, n // eta) of them (ties: the earlier trial)."""

        def prune(self, study, trial) -> bool:
            step = trial.last_step
            if step is None:
                return False
            rung = [(-t.intermediate_values[step], t.number) for t in study.get_trials(deepcopy=False)
                    if step in t.intermediate_values]
            keep = sorted(rung)[: max(1, len(rung) // eta)]
            return (-trial.intermediate_values[step], trial.number) not in keep

    return HalvingPruner()


def seed_metrics(per_seed: list[TrialResults]) -> dict:
    """A candidate's learned score at one rung: pooled over its seeds' trials, with the across-seed
    t-interval of the seed means (None with one seed) and the pooled trials' interval."""
    score = np.concatenate([t.score for t in per_seed])
    s = trial_summary(score, np.concatenate([t.completion_step for t in per_seed]),
                      np.concatenate([t.failed for t in per_seed]))
    seeds = stats.mean_summary([float(t.score.mean()) for t in per_seed])
    return {"score": s["mean"], "score_ci95": seeds["ci95"], "score_trials_ci95": s["ci95"],
            "failure_rate": s["failure_rate"], "failure_ci95": s["failure_ci95"],
            "seed_scores": [float(t.score.mean()) for t in per_seed], "trials": s["trials"]}


def halving(space: SearchSpace, candidates: list[Comp], train: TrainFn) -> dict[Comp, list[dict]]:
    """Successive halving over seeds and episodes. Returns each candidate's metrics per rung it reached."""
    import optuna

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    study = optuna.create_study(direction="maximize", pruner=_halving_pruner(space.eta),
                                storage=optuna.storages.InMemoryStorage())
    trials = {}
    for c in candidates:
        trials[c] = study.ask()
        trials[c].set_user_attr("composition", label(c, ATTRIBUTES))
    history: dict[Comp, list[dict]] = {c: [] for c in candidates}
    alive = list(candidates)
    budgets = space.rung_budgets()
    for r, (seeds, episodes) in enumerate(budgets):
        res = train(r, seeds, episodes, alive)
        for c in alive:
            m = {"rung": r, "seeds": seeds, "episodes": episodes, **seed_metrics(res[c])}
            history[c].append(m)
            trials[c].report(m["score"], r)
        if r == len(budgets) - 1:
            for c in alive:
                study.tell(trials[c], history[c][-1]["score"])
            break
        keep = [c for c in alive if not trials[c].should_prune()]
        for c in alive:
            if c not in keep:
                study.tell(trials[c], state=optuna.trial.TrialState.PRUNED)
        alive = keep
    return history


def rung_labels(r: int, comp: Comp, seeds: int) -> list[str]:
    return [f"r{r}/{label(comp, ATTRIBUTES)}/s{s}" for s in range(seeds)]


def rung_configs(space: SearchSpace, r: int, seeds: int, episodes: int, comps: list[Comp]):
    """(configs, labels, variants) of one rung: every candidate x seed, stackable in one Trainer."""
    from core.learning.config import TrainConfig

    configs, labels, variants = [], [], []
    for c in comps:
        team = space.team(c)
        for s, lab in enumerate(rung_labels(r, c, seeds)):
            configs.append(TrainConfig(space.scenario, team, episodes=episodes, seed=space.seed + s,
                                       reward=space.reward, learner=space.learner,
                                       preset=space.preset or "search").validate())
            labels.append(lab)
            variants.append(label(c, ATTRIBUTES))
    return configs, labels, variants


def local_trainer(space: SearchSpace, on_progress: ProgressFn | None = None, run=None) -> TrainFn:
    """Stage two's training through core.experiments.pipeline (htlab search): each rung's plan run by
    `run(plan, on_progress)`, in this process by default (pipeline.run), or by a caller's worker processes."""
    from core.experiments import pipeline

    def train(r: int, seeds: int, episodes: int, comps: list[Comp]) -> dict[Comp, list[TrialResults]]:
        configs, labels, _ = rung_configs(space, r, seeds, episodes, comps)
        plan = pipeline.make_plan(f"search-rung{r}", configs, eval_config(space), labels=labels)
        results = (run or pipeline.run)(plan, on_progress)
        return {c: [results[lab]["trials"] for lab in rung_labels(r, c, seeds)] for c in comps}

    return train


# ---------------------------------------------------------------------------------------------- results
def results(space: SearchSpace, rows: list[dict], selected: list[tuple[Comp, str]],
            history: dict[Comp, list[dict]], info: dict, runs: dict[Comp, list[list[int]]] | None = None) -> dict:
    """The search's summary: the ranked table, the scatter of learned score vs potential (rung 0, where
    every trained candidate had the same budget) with Spearman's rho, and the Pareto front of learned
    score vs failure rate and cost on the same data."""
    why = dict(selected)
    table = []
    for rank, r in enumerate(rows, 1):
        c = r["composition"]
        h = history.get(c, [])
        last = h[-1] if h else {}
        table.append({
            "rank": rank, "label": label(c, space.varied), "agents": [dict(zip(ATTRIBUTES, t, strict=True)) for t in c],
            "potential": r["potential"], "method": r["method"], "potential_ci95": r["potential_ci95"],
            "planner": r.get("planner"), "planner_ci95": r.get("planner_ci95"),
            "planner_method": r.get("planner_method"), "planner_rank": r.get("planner_rank"), "cost": r["cost"],
            "selected": why.get(c), "stage": len(h), "score": last.get("score"), "score_ci95": last.get("score_ci95"),
            "failure_rate": last.get("failure_rate"), "failure_ci95": last.get("failure_ci95"),
            "seeds": last.get("seeds"), "episodes": last.get("episodes"),
            "rung_scores": [m["score"] for m in h], "run_ids": (runs or {}).get(c, []),
        })
    trained = [t for t in table if t["stage"] > 0]
    first = {c: h[0] for c, h in history.items() if h}
    pts = [(t, first[rows[t["rank"] - 1]["composition"]]) for t in trained]
    rho, p = stats.rank_correlation([t["potential"] for t, _ in pts], [m["score"] for _, m in pts]) if pts \
        else (math.nan, math.nan)
    has_planner = bool(pts) and all(t["planner"] is not None for t, _ in pts)
    rho_pl, p_pl = stats.rank_correlation([t["planner"] for t, _ in pts], [m["score"] for _, m in pts]) \
        if has_planner else (math.nan, math.nan)
    front = pareto([(m["score"], m["failure_rate"], t["cost"]) for t, m in pts], (1, -1, -1)) if pts else []
    budgets = space.rung_budgets()
    points = [{"rank": t["rank"], "label": t["label"], "potential": t["potential"], "planner": t["planner"],
               "planner_rank": t["planner_rank"], "score": m["score"],
               "score_ci95": m["score_ci95"], "failure_rate": m["failure_rate"], "cost": t["cost"],
               "selected": t["selected"], "pareto": f} for (t, m), f in zip(pts, front, strict=True)]
    return _finite({
        "space": space.to_dict(), "stage_one": info,
        "rungs": [{"rung": r, "seeds": s, "episodes": e,
                   "candidates": sum(1 for h in history.values() if len(h) > r)} for r, (s, e) in enumerate(budgets)],
        "ranked": table,
        "scatter": {"rung": 0, "seeds": budgets[0][0], "episodes": budgets[0][1], "points": points,
                    "spearman": _num(rho), "p_value": _num(p),  # learned score against the potential
                    "spearman_planner": _num(rho_pl), "p_value_planner": _num(p_pl)},  # ... against the planner
        "pareto": {"rung": 0, "objectives": ["score (max)", "failure_rate (min)", "cost (min)"],
                   "front": [q["rank"] for q in points if q["pareto"]]},
        "best": next((t["rank"] for t in sorted(trained, key=lambda t: (-t["stage"], -(t["score"] or -math.inf)))),
                     None),
    })


def _finite(x):
    """Strict JSON: a NaN or infinity (an interval of one trial) becomes None, tuples lists."""
    if isinstance(x, dict):
        return {k: _finite(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_finite(v) for v in x]
    if isinstance(x, float | np.floating):
        return float(x) if math.isfinite(x) else None
    return x


def run(space: SearchSpace, train: TrainFn | None = None, on_progress: ProgressFn | None = None) -> dict:
    """The whole search in this process: stage one, the candidates, halving, the summary."""
    rows, info = stage_one(space)
    selected = select(space, rows)
    history = halving(space, [c for c, _ in selected], train or local_trainer(space, on_progress))
    return results(space, rows, selected, history, info)


__all__ = ["EVAL_BASELINES", "Planners", "Potentials", "Scorer", "SolveFn", "eval_config", "halving", "local_trainer",
           "pareto", "planner_ranks", "potential_key", "results", "run", "rung_configs", "rung_labels", "sample",
           "seed_metrics", "select", "stage_one"]
