"""Evaluation protocol (Sec. III): N trials of a trained team in one batched call.

Per trial: the discounted system score, the first step at which all demands
are 0 (from the sudden event on, if any), and whether the team failed (not
done by the deadline). The baselines (random, stay, worst-believed house)
run on the very same trials: same keys, so same initial states and, where
their actions agree, same draws. So does `optimum`, the team's potential
(core.potential.exact): the exact centralised full-information policy when the
state fits the solver's budget, else the look-ahead heuristic, labelled so; it
knows the state. And `planner` (core.potential.planner): every agent alone, from
its own belief, by QMDP on the optimum's Q-values (beyond the budget the
look-ahead from its belief, labelled heuristic); it knows the model, never the
state. Every summary then gets `potential_fraction` and `planner_fraction`, the
share of the way from random to the optimum and to the planner on the same
trials (`fractions`, the one place they are computed).

Beside the partial-credit score every trial has its completion-only score: the
discounted system score with `system_w = 0` (1 per step with every demand at
0). Without a sudden event the all-zero state is absorbing, so it is a function
of the completion step (`completion_only_score`); a sudden event can undo a
completion before it, which the completion step (counted from the event on)
does not see, so the rollout sums it directly.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace

import numpy as np

from core import stats
from core.model import env, rng
from core.model.policies import BASELINES, decide, random_policy, stay_policy, worst_believed_policy
from core.potential import exact as potential
from core.potential import planner as planner_mod
from core.potential import sharing as potential_stats
from core.spec.specs import ScenarioSpec, SpecError, TeamSpec, _int

S_EVAL = 9001
EVAL_SEED = 20_000  # evaluation keys live apart from every training episode's keys
OPTIMUM = "optimum"
PLANNER = planner_mod.PLANNER
ALL_BASELINES = (*BASELINES, OPTIMUM, PLANNER)


@dataclass(frozen=True)
class EvalConfig:
    trials: int = 2000
    seed: int = EVAL_SEED
    auxiliary: bool | None = None  # None: active when the scenario has auxiliary houses
    heavy: bool = False
    sudden_event: int | None = None  # None: the scenario's own (if any)
    deadline: int | None = None  # None: the scenario's deadline, else the horizon
    horizon: int | None = None  # None: the scenario's horizon
    baselines: tuple[str, ...] = ALL_BASELINES

    def validate(self, scenario: ScenarioSpec, prefix: str = "evaluation") -> EvalConfig:
        h = _int(f"{prefix}.horizon", self.horizon, 1, 500) if self.horizon is not None else scenario.horizon
        ev = self.sudden_event
        ev = None if ev is None else _int(f"{prefix}.sudden_event", ev, 1, h)
        dl = None if self.deadline is None else _int(f"{prefix}.deadline", self.deadline, 1, h)
        bad = [b for b in self.baselines if b not in ALL_BASELINES]
        if bad:
            raise SpecError(f"{prefix}.baselines", f"must be among {', '.join(ALL_BASELINES)}, got {bad[0]!r}")
        return replace(self, trials=_int(f"{prefix}.trials", self.trials, 1, 100_000),
                       seed=_int(f"{prefix}.seed", self.seed, 0, 2**63 - 1), sudden_event=ev, deadline=dl,
                       horizon=h, baselines=tuple(self.baselines))

    def scenario_for(self, scenario: ScenarioSpec) -> ScenarioSpec:
        h = self.horizon or scenario.horizon
        return replace(scenario, horizon=h,
                       sudden_event=self.sudden_event if self.sudden_event is not None else scenario.sudden_event,
                       deadline=self.deadline if self.deadline is not None else scenario.deadline).validate()


@dataclass(frozen=True)
class TrialResults:
    score: np.ndarray  # [N] discounted system score (the scenario's system_w: partial credit)
    completion_step: np.ndarray  # [N] int, -1 if never complete
    failed: np.ndarray  # [N] bool
    completion_score: np.ndarray | None = None  # [N] the same score with system_w = 0; None: not recorded

    def summary(self) -> dict:
        return summarize(self.score, self.completion_step, self.failed, self.completion_score)

    def rows(self) -> list[dict]:
        cs = self.completion_score if self.completion_score is not None else [None] * len(self.score)
        return [
            {"trial": i, "score": float(s), "completion_step": (int(c) if c >= 0 else None), "failed": bool(f),
             "completion_score": None if x is None else float(x)}
            for i, (s, c, f, x) in enumerate(zip(self.score, self.completion_step, self.failed, cs, strict=True))
        ]

    def part(self, sl: slice) -> TrialResults:
        cs = None if self.completion_score is None else self.completion_score[sl]
        return TrialResults(self.score[sl], self.completion_step[sl], self.failed[sl], cs)


def completion_only_score(completion_step: np.ndarray, horizon: int, discount: float) -> np.ndarray:
    """The discounted score with system_w = 0 from the first completion step c (1-based; -1: never), when the
    all-zero state is absorbing (no sudden event): reward 1 after every step c..h, sum_{t=c-1}^{h-1} gamma^t."""
    c = np.asarray(completion_step)
    steps = np.arange(horizon)
    disc = discount ** steps.astype(float)
    tail = np.concatenate([np.cumsum(disc[::-1])[::-1], [0.0]])  # tail[k] = sum_{t>=k} gamma^t
    return np.where(c >= 1, tail[np.clip(c - 1, 0, horizon)], 0.0)


@dataclass(frozen=True)
class OptimumResults(TrialResults):
    """The optimum's trials, and what it is: `potential` (value, method, states, seconds, sharing)."""

    potential: dict = field(default_factory=dict)


@dataclass(frozen=True)
class PlannerResults(TrialResults):
    """The planner's trials, and what it is: `planner` (method, knows, tables, seconds)."""

    planner: dict = field(default_factory=dict)


def mean_ci(x: np.ndarray) -> tuple[float, float, float, float]:
    """Mean, std and the 95% t-interval of the mean (core.stats; NaN where it does not exist)."""
    return tuple(stats.t_interval(x)[:4])


def summarize(score, completion, failed, completion_score=None) -> dict:
    m, s, lo, hi = mean_ci(score)
    done = completion >= 0
    cm, cs, clo, chi = mean_ci(completion[done]) if done.any() else (None,) * 4
    fr, flo, fhi, _ = stats.proportion(failed)  # Wilson, as everywhere
    return {
        "trials": int(len(score)), "mean": m, "std": s, "ci95": [lo, hi],
        "failure_rate": fr, "failure_ci95": [flo, fhi],
        "completed": float(done.mean()), "completion_step_mean": cm, "completion_step_std": cs,
        "completion_step_ci95": [clo, chi] if cm is not None else None,
        **completion_summary(completion_score),
    }


def completion_summary(completion_score) -> dict:
    """The completion-only score's mean and 95% t-interval (None when the trials did not record it)."""
    if completion_score is None or len(completion_score) == 0:
        return {"completion_score": None, "completion_score_ci95": None}
    m, _, lo, hi = mean_ci(np.asarray(completion_score, dtype=float))
    return {"completion_score": m, "completion_score_ci95": [lo, hi]}


Policy = Callable[[env.EnvState, int], np.ndarray]


def rollout(params: env.EnvParams, keys: np.ndarray, policy: Policy, deadline: int) -> TrialResults:
    """Run the batch to the horizon; the score discounts the system reward by the scenario's discount."""
    s = params.scenario
    state = env.reset(keys, params)
    score, only = np.zeros(params.batch), np.zeros(params.batch)
    for t in range(s.horizon):
        state, info = env.step(state, policy(state, t), params)
        score += s.discount**t * info.system_reward
        only += s.discount**t * (state.levels == 0).reshape(params.batch, -1).all(-1)  # system_w = 0
    comp = state.completion
    failed = (comp < 0) | (comp > deadline)
    return TrialResults(score, comp, failed, only)


def eval_params(scenario: ScenarioSpec, teams: list[TeamSpec], cfg: EvalConfig) -> env.EnvParams:
    sc = cfg.scenario_for(scenario)
    return env.make_params(sc, teams, cfg.trials, evaluation=True, heavy=cfg.heavy or None,
                           auxiliary=cfg.auxiliary, sudden_event=sc.sudden_event)


def trial_keys(cfg: EvalConfig, n_teams: int) -> np.ndarray:
    """Every team is evaluated on the same trials: trial i has the same key for all teams."""
    return np.tile(rng.seed_keys(cfg.seed, cfg.trials), n_teams)


def thetas(teams: list[TeamSpec], trials: int) -> np.ndarray:
    """[K trials, n] every row's θ (NaN: rational), team-major as core.model.env.make_params lays rows out."""
    theta = np.array([[np.nan if a.theta is None else a.theta for a in t.agents] for t in teams])
    return np.repeat(theta, trials, axis=0)


def learned_policy(q_fn: Callable[[env.EnvState], np.ndarray], theta: np.ndarray) -> Policy:
    """Greedy for rational agents, Eq. 7 for noisy-rational ones; no exploration. `q_fn` gets the
    whole EnvState: a network may read what its agent received besides its belief (learner inputs)."""

    def policy(state: env.EnvState, t: int) -> np.ndarray:
        u = rng.uniform(rng.derive(state.keys, S_EVAL, t), 0, (theta.shape[1],))
        return decide(q_fn(state), theta, u)

    return policy


def baseline_policy(name: str, params: env.EnvParams) -> Policy:
    p = params.scenario.houses

    def policy(state: env.EnvState, t: int) -> np.ndarray:
        if name == "random":
            return random_policy(rng.uniform(rng.derive(state.keys, S_EVAL + 1, t), 0, (params.n,)), p)
        if name == "stay":
            return stay_policy(params.batch, params.n, p)
        return worst_believed_policy(state.belief)

    return policy


def planner_policy(params: env.EnvParams, teams: list[TeamSpec]) -> tuple[Policy, object]:
    """(the planner as a Policy, its values) for len(teams) stacked teams of params: each agent decides from
    its own belief with the same uniforms and decision rule as a learned team (learned_policy)."""
    values = planner_mod.planner_values(params, len(teams))
    return learned_policy(values, thetas(teams, params.batch // len(teams))), values


def evaluate_baselines(scenario: ScenarioSpec, team: TeamSpec, cfg: EvalConfig) -> dict[str, TrialResults]:
    cfg = cfg.validate(scenario)
    params = eval_params(scenario, [team], cfg)
    deadline = params.scenario.deadline or params.scenario.horizon
    keys = trial_keys(cfg, 1)
    out: dict[str, TrialResults] = {}
    cached = potential.is_cached(params)
    if PLANNER in cfg.baselines:  # the planner's tables are read from the solve itself: solve once, for both
        planner_mod.tables_for(params)
    for b in cfg.baselines:
        if b == OPTIMUM:
            out[b] = evaluate_optimum(team, cfg, params, keys, deadline, cached)
        elif b == PLANNER:
            out[b] = evaluate_planner(team, cfg, params, keys, deadline)
        else:
            out[b] = rollout(params, keys, baseline_policy(b, params), deadline)
    return out


_OPTIMUM_RUNS: dict[tuple, OptimumResults] = {}  # in-process: a study's variants often share capabilities
_OPTIMUM_RUNS_MAX = 64


def _optimum_key(team: TeamSpec, cfg: EvalConfig, params: env.EnvParams) -> tuple:
    # The optimum reads the true state, whose law depends on the capabilities alone: theta, b_th, u and w
    # change the agents' beliefs and choices, never a centralised full-information policy's trials.
    return (params.scenario, tuple(a.capabilities for a in team.agents), cfg, params.aux_active, params.sudden_event)


def evaluate_optimum(team: TeamSpec, cfg: EvalConfig, params: env.EnvParams, keys: np.ndarray,
                     deadline: int, cached: bool | None = None) -> OptimumResults:
    """The potential on the evaluation's trials: the exact policy if it fits, else the heuristic
    (core.potential.exact.optimum_policy; the exact solution is cached in-process per env, and the trials
    of the heuristic, the slow one, per capabilities and protocol)."""
    key = _optimum_key(team, cfg, params)
    if key in _OPTIMUM_RUNS:
        return _OPTIMUM_RUNS[key]
    res = _evaluate_optimum(cfg, params, keys, deadline, cached)
    if res.potential["method"] == "heuristic":
        if len(_OPTIMUM_RUNS) >= _OPTIMUM_RUNS_MAX:
            _OPTIMUM_RUNS.pop(next(iter(_OPTIMUM_RUNS)))
        _OPTIMUM_RUNS[key] = res
    return res


def _evaluate_optimum(cfg: EvalConfig, params: env.EnvParams, keys: np.ndarray, deadline: int,
                      cached: bool | None = None) -> OptimumResults:
    from core.potential.heuristic import WINDOW

    sc, t0 = params.scenario, time.perf_counter()
    heavy = cfg.heavy or None
    start = "heavy" if (cfg.heavy or sc.initial == "heavy") else "random"
    cached = potential.is_cached(params) if cached is None else cached  # solved before this evaluation
    policy = potential.optimum_policy(params)
    sol = policy.solution if isinstance(policy, potential.OptimalPolicy) else None
    counted = potential_stats.CountingPolicy(policy, sc.houses, params.tables.levels)
    res = rollout(params, keys, counted, deadline)
    first, every = counted.first.result(), counted.all.result()
    info = {"method": "exact" if sol is not None else "heuristic", "states": potential.Problem(params).states,
            "joint_actions": sc.houses ** params.n, "horizon": sc.horizon, "start": start,
            "shared_first": first["shared"], "shared_first_by_level": first["by_level"],
            "shared_episode": every["shared"], "shared_episode_by_level": every["by_level"]}
    if sol is not None:
        starts = {name: {"value": sol.value(h), **_first(potential_stats.first_decision(sol, h))}
                  for name, h in (("random", False), ("heavy", True))}
        # the first decision's sharing exact over b⁰, not the trials' sample
        info.update(value=sol.value(heavy), seconds=sol.seconds, cpu_seconds=sol.cpu_seconds, cached=cached,
                    starts=starts,
                    **{k: starts[start][k] for k in ("shared_first", "shared_first_by_level")})
    else:
        info.update(value=float(res.score.mean()), seconds=time.perf_counter() - t0, cached=False,
                    window=WINDOW, search="exhaustive" if policy.problem is not None else "coordinate ascent",
                    note="a full-information policy, not an optimum: no bound")
    return OptimumResults(res.score, res.completion_step, res.failed, res.completion_score, potential=info)


_PLANNER_RUNS: dict[tuple, PlannerResults] = {}  # the seeds of one variant share it (the planner is not trained)
_PLANNER_RUNS_MAX = 64


def evaluate_planner(team: TeamSpec, cfg: EvalConfig, params: env.EnvParams, keys: np.ndarray,
                     deadline: int) -> PlannerResults:
    """The planner on the evaluation's trials (core.potential.planner; cached in-process per team and protocol:
    unlike the optimum it depends on every field of the team, its beliefs and decisions too)."""
    key = (params.scenario, team, replace(cfg, baselines=()), params.aux_active, params.sudden_event)
    if key in _PLANNER_RUNS:
        return _PLANNER_RUNS[key]
    t0, c0 = time.perf_counter(), time.process_time()
    policy, values = planner_policy(params, [team])
    res = rollout(params, keys, policy, deadline)
    part = values.parts[0]
    info = {"method": values.method, "knows": planner_mod.KNOWS, "seconds": time.perf_counter() - t0,
            "cpu_seconds": time.process_time() - c0}
    if values.method == "exact":
        info.update(tables="kept" if part.tables.kept else "per step",
                    table_bytes=planner_mod.table_bytes(part.tables.solution.problem))
    else:
        info.update(window=part.look.window, search="exhaustive" if part.small else "coordinate ascent",
                    note="the look-ahead heuristic planned from the agent's own belief: no optimum behind it")
    out = PlannerResults(res.score, res.completion_step, res.failed, res.completion_score, planner=info)
    if len(_PLANNER_RUNS) >= _PLANNER_RUNS_MAX:
        _PLANNER_RUNS.pop(next(iter(_PLANNER_RUNS)))
    _PLANNER_RUNS[key] = out
    return out


def potential_report(scenario: ScenarioSpec, team: TeamSpec, cfg: EvalConfig) -> dict:
    """What a team could reach before any training (`htlab potential`, /api/potential, a potential job, the
    composer's live estimate): `potential`'s fields, and the summaries of the optimum (`simulated`), of the
    planner (`planner`, with its method and what it knows) and of random on the same trials, under cfg."""
    base = evaluate_baselines(scenario, team, replace(cfg, baselines=("random", OPTIMUM, PLANNER)))
    r = report(base[OPTIMUM], base)
    planner = {**r["baselines"][PLANNER], "method": r["planner"]["method"], "knows": r["planner"]["knows"]}
    return {**r["potential"], "trials": cfg.trials, "simulated": r["baselines"][OPTIMUM], "planner": planner,
            "random": r["baselines"]["random"]}


def _first(s: dict) -> dict:
    return {"shared_first": s["shared"], "shared_first_by_level": s["by_level"]}


def evaluate_nets(net, teams: list[TeamSpec], scenario: ScenarioSpec, cfg: EvalConfig) -> list[TrialResults]:
    """Evaluate K stacked teams (net has K*n groups) on the same N trials, in one batched call."""
    from core.learning.inputs import q_values  # learner imports evaluation's callers, not the other way round

    cfg = cfg.validate(scenario)
    K, n = len(teams), teams[0].n
    params = eval_params(scenario, teams, cfg)
    policy = learned_policy(lambda b: q_values(net, b, K, n), thetas(teams, cfg.trials))
    res = rollout(params, trial_keys(cfg, K), policy, params.scenario.deadline or params.scenario.horizon)
    N = cfg.trials
    return [res.part(slice(k * N, (k + 1) * N)) for k in range(K)]


def fraction(mean: float | None, lo: float | None, hi: float | None) -> float | None:
    """The share of the way from lo to hi that mean goes: (mean - lo) / (hi - lo); None if any is missing or
    hi and lo are equal."""
    if mean is None or lo is None or hi is None or abs(hi - lo) <= 1e-12:
        return None
    return (float(mean) - float(lo)) / (float(hi) - float(lo))


def fractions(mean: float | None, means: dict[str, float | None]) -> dict[str, float | None]:
    """THE place the shares are computed: `potential_fraction` of the way from random to the optimum and
    `planner_fraction` from random to the planner, from the baselines' mean scores on the same trials."""
    lo = means.get("random")
    return {"potential_fraction": fraction(mean, lo, means.get(OPTIMUM)),
            "planner_fraction": fraction(mean, lo, means.get(PLANNER))}


def report(learned: TrialResults, baselines: dict[str, TrialResults]) -> dict:
    """Summary of a team beside its baselines on the same trials. With the `optimum` baseline `potential`
    says what it is, with `planner` `planner` does, and every summary gets `fractions`: potential_fraction =
    (mean - random mean) / (optimum mean - random mean) and planner_fraction the same to the planner's mean
    (None without those baselines, or if equal)."""
    out = {"team": learned.summary(), "baselines": {k: v.summary() for k, v in baselines.items()}}
    means = {k: float(v.score.mean()) for k, v in baselines.items()}
    for s in (out["team"], *out["baselines"].values()):
        s.update(fractions(s["mean"], means))
    opt, plan = baselines.get(OPTIMUM), baselines.get(PLANNER)
    if isinstance(opt, OptimumResults):
        out["potential"] = {**opt.potential, "knows": planner_mod.POTENTIAL_KNOWS}
    if isinstance(plan, PlannerResults):
        out["planner"] = dict(plan.planner)
    return out
