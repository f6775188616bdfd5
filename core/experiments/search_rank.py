"""Design search, stage one (core.experiments.search runs both stages): every admissible composition of a
SearchSpace ranked by its potential (core.potential.exact; beyond the budget the look-ahead heuristic,
labelled so, over `potential_trials` simulated trials) and scored by its planner (core.potential.planner:
each agent alone from its own belief; over `planner_trials` evaluation trials), no training. Where the space
has more than `enumerate_max` compositions, Optuna samples it by potential (ask/tell; TPE, or NSGA-II on
potential vs cost for the objective "score_cost"), each sample made canonical."""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import replace

from core import stats
from core.evaluation.evaluate import OPTIMUM, PLANNER, EvalConfig, eval_params, evaluate_baselines
from core.experiments.search_space import Comp, SearchSpace
from core.potential import exact as potential
from core.spec.specs import ATTRIBUTES

EVAL_BASELINES = ("random", OPTIMUM, PLANNER)  # stage two's evaluations: both fractions on every run
ProgressFn = Callable[[int, int], None]


def _num(x):
    return None if x is None or (isinstance(x, float) and not math.isfinite(x)) else x


def eval_config(space: SearchSpace) -> EvalConfig:
    return EvalConfig(trials=space.trials, baselines=EVAL_BASELINES).validate(space.scenario)


# ---------------------------------------------------------------------------------------------- stage one
def potential_key(space: SearchSpace, comp: Comp) -> tuple:
    """What the potential depends on: the multiset of (fire, rescue) (fire alone without rescue)."""
    d = space.scenario.demands
    return tuple(sorted(t[:d] for t in comp))


class Potentials:
    """The potential of compositions, memoised per `potential_key`."""

    def __init__(self, space: SearchSpace):
        self.space, self.ec = space, eval_config(space)
        self.memo: dict[tuple, dict] = {}

    def __call__(self, comp: Comp) -> dict:
        key = potential_key(self.space, comp)
        if key not in self.memo:
            self.memo[key] = self._compute(comp)
        return self.memo[key]

    def _compute(self, comp: Comp) -> dict:
        sp, ec = self.space, self.ec
        team = sp.team(comp)
        t0 = time.process_time()
        sol = potential.solved(eval_params(sp.scenario, [team], replace(ec, trials=1)))
        if sol is not None:
            return {"value": sol.value(ec.heavy or None), "method": "exact", "cpu_seconds": time.process_time() - t0}
        res = evaluate_baselines(sp.scenario, team, replace(ec, trials=sp.potential_trials, baselines=(OPTIMUM,)))
        s = res[OPTIMUM].summary()
        return {"value": s["mean"], "method": "heuristic", "ci95": s["ci95"], "trials": sp.potential_trials,
                "cpu_seconds": time.process_time() - t0}


class Planners:
    """The planner's score of compositions (memoised per composition: it depends on every attribute)."""

    def __init__(self, space: SearchSpace):
        self.space, self.ec = space, eval_config(space)
        self.memo: dict[Comp, dict] = {}

    def __call__(self, comp: Comp) -> dict:
        if comp not in self.memo:
            sp = self.space
            t0 = time.process_time()
            res = evaluate_baselines(sp.scenario, sp.team(comp), replace(self.ec, trials=sp.planner_trials,
                                                                         baselines=(PLANNER,)))[PLANNER]
            s = res.summary()
            self.memo[comp] = {"value": s["mean"], "ci95": s["ci95"], "method": res.planner["method"],
                               "trials": sp.planner_trials, "cpu_seconds": time.process_time() - t0}
        return self.memo[comp]


# stage one's values of compositions computed elsewhere (an executor's processes, pieces or tasks, each
# through a Scorer), in order: [{"potential": ..., "planner": ...} of each]
SolveFn = Callable[[list[Comp]], list[dict]]


class Scorer:
    """Stage one's values of one composition at a time in this process: the planner first (its tables come
    out of the solve, which the potential then reuses). What a worker, piece or Ray task runs."""

    def __init__(self, space: SearchSpace):
        self.pot, self.plan = Potentials(space), Planners(space)

    def __call__(self, comp: Comp) -> dict:
        planner = self.plan(comp)
        return {"potential": self.pot(comp), "planner": planner}


def planner_ranks(rows: list[dict]) -> list[int]:
    """Each row's rank by planner score (1 = best; ties: lower cost, then the canonical order)."""
    order = sorted(range(len(rows)), key=lambda i: (-rows[i]["planner"], rows[i]["cost"], rows[i]["composition"]))
    rank = [0] * len(rows)
    for r, i in enumerate(order, 1):
        rank[i] = r
    return rank


def stage_one(space: SearchSpace, on_progress: ProgressFn | None = None,
              check_stop: Callable[[], None] | None = None, solve: SolveFn | None = None) -> tuple[list[dict], dict]:
    """Every admissible composition (or a sample) with its potential, planner score and cost, best potential
    first (ties: lower cost, then the canonical order), each with its `planner_rank`. Progress (done, total)
    counts the compositions done (a sampled space: its potentials while sampling are the first half, the
    planner scores the second). Returns (rows, info). `solve`: where the values are computed (default: here);
    an enumerated space's compositions go to it all at once, a sampled one's one by one as Optuna asks (the
    samples' planners come with their potentials, so its progress counts only the sampling)."""
    t0, c0 = time.perf_counter(), time.process_time()
    pot, plan = Potentials(space), Planners(space)

    def known(comps: list[Comp]) -> None:  # what `solve` computes, into the memos the loops below read
        todo = list(dict.fromkeys(c for c in comps if c not in plan.memo))
        if solve is not None and todo:
            for c, r in zip(todo, solve(todo), strict=True):
                plan.memo[c] = r["planner"]
                pot.memo.setdefault(potential_key(space, c), r["potential"])

    count = space.count(space.enumerate_max)
    if count <= space.enumerate_max:
        comps, mode = list(space.enumerate()), "enumerated"
        known(comps)
        values = {}
        for k, c in enumerate(comps):
            if check_stop:
                check_stop()
            plan(c)  # first: the planner's tables come out of the solve, which the potential then reuses
            values[c] = pot(c)
            if on_progress:
                on_progress(k + 1, len(comps))
    else:
        half = (lambda k, n: on_progress(k, 2 * n)) if on_progress else None  # sampling: the first half
        ask = pot if solve is None else (lambda c: (known([c]), pot(c))[1])
        values, mode = sample(space, ask, half, check_stop), "sampled"
        comps = list(values)
        for k, c in enumerate(comps):  # then the planner of every sampled composition, on the same trials
            if check_stop:
                check_stop()
            plan(c)
            if on_progress:
                on_progress(len(comps) + k + 1, 2 * len(comps))
    planner_cpu = sum(plan.memo[c]["cpu_seconds"] for c in comps)  # where it ran (with its solve)
    rows = [{"composition": c, "potential": values[c]["value"], "method": values[c]["method"],
             "potential_ci95": values[c].get("ci95"), "planner": plan.memo[c]["value"],
             "planner_ci95": plan.memo[c]["ci95"], "planner_method": plan.memo[c]["method"],
             "cost": space.cost_of(c)} for c in comps]
    rows.sort(key=lambda r: (-r["potential"], r["cost"], r["composition"]))
    for r, rank in zip(rows, planner_ranks(rows), strict=True):
        r["planner_rank"] = rank
    rho, p = stats.rank_correlation([r["potential"] for r in rows], [r["planner"] for r in rows]) \
        if len(rows) > 1 else (math.nan, math.nan)
    info = {"mode": mode, "admissible": count if mode == "enumerated" else None,
            "admissible_more_than": space.enumerate_max if mode == "sampled" else None,
            "ranked": len(rows), "solves": len(pot.memo), "seconds": time.perf_counter() - t0,
            "cpu_seconds": time.process_time() - c0, "planner_cpu_seconds": planner_cpu,
            "planner_trials": space.planner_trials, "methods": sorted({r["method"] for r in rows}),
            "planner_methods": sorted({r["planner_method"] for r in rows}),
            "spearman_potential_planner": _num(rho), "p_value_potential_planner": _num(p)}
    return rows, info


def _propose(space: SearchSpace, trial) -> Comp | None:
    """A composition from an Optuna trial: each agent's varied capabilities suggested, the last agent's
    mean-budgeted ones derived from the team sum; None when that falls outside the range or the cost."""
    targets, n = space.targets(), space.team_size
    agents = []
    for i in range(n):
        t = []
        for j, a in enumerate(ATTRIBUTES):
            lo, hi = space.ranges[a]
            if lo == hi:
                t.append(lo)
            elif j in targets and i == n - 1:
                t.append(targets[j] - sum(x[j] for x in agents))
            else:
                t.append(trial.suggest_int(f"a{i}.{a}", lo, hi))
        agents.append(tuple(t))
    comp = tuple(sorted(agents))
    return comp if space.admissible(comp) else None


def sample(space: SearchSpace, pot: Callable[[Comp], dict], on_progress: ProgressFn | None = None,
           check_stop: Callable[[], None] | None = None) -> dict[Comp, dict]:
    """`samples` distinct admissible compositions found by Optuna (at most 20 asks per sample)."""
    import optuna

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    multi = space.objective == "score_cost"
    sampler = (optuna.samplers.NSGAIISampler(seed=space.seed) if multi
               else optuna.samplers.TPESampler(seed=space.seed))
    study = optuna.create_study(directions=["maximize", "minimize"] if multi else ["maximize"], sampler=sampler,
                                storage=optuna.storages.InMemoryStorage())
    seen: dict[Comp, dict] = {}
    for _ in range(20 * space.samples):
        if len(seen) >= space.samples:
            break
        if check_stop:
            check_stop()
        trial = study.ask()
        comp = _propose(space, trial)
        if comp is None:
            study.tell(trial, state=optuna.trial.TrialState.FAIL)
            continue
        if comp not in seen:
            seen[comp] = pot(comp)
            if on_progress:
                on_progress(len(seen), space.samples)
        v = seen[comp]["value"]
        study.tell(trial, [v, space.cost_of(comp)] if multi else v)
    return seen
