"""core.potential.planner: each agent alone, from its own belief, by QMDP on the exact optimum's Q-values.

Held to a plain loop reference (explicit loops over joint states with the belief product, one agent at
a time, on the loop reference's own Q: tests/core/test_potential.py); with beliefs equal to the true
state it plays the optimum; it plays the same trials as every other baseline; stacked teams give what
each gives alone; tables kept whole and recomputed per step agree; the heuristic variant beyond the
budget is labelled and plays the heuristic's plan from delta beliefs."""

import dataclasses

import numpy as np
import pytest
from core_strategies import scenarios, teams
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from test_potential import CASES, loop_reference, team_of

from core.evaluation import evaluate as E
from core.model import env
from core.model.policies import decide
from core.potential import planner as P
from core.potential.exact import OptimalPolicy, problem_for, solve
from core.potential.heuristic import LookaheadPolicy
from core.potential.planner_heuristic import BeliefLookahead
from core.spec import presets
from core.spec.specs import AgentSpec, ScenarioSpec, TeamSpec


def _beliefs(rng, B, n, p, D, L):
    """Random beliefs, some of their levels exactly 0 (as a belief at u = 0 can have)."""
    b = rng.dirichlet(np.ones(L), size=(B, n, p, D))
    b[rng.random(b.shape) < 0.2] = 0.0
    b[b.sum(-1) == 0] = 1.0 / L
    return b / b.sum(-1, keepdims=True)


def loop_values(sc, team, kw, sol, Q_ref, belief, t):
    """[B, n, p] by explicit loops: for every trial, agent and house, the sum over every joint state of the
    belief's product of marginals times the reference Q of (a, the optimum's part for the others), plus the
    tie rule's bonus on the optimum's own house."""
    pb = sol.problem
    q, D = pb.dims[:2]
    p, n = sc.houses, team.n
    bonus = P.prefer(sol)
    states = sorted({s for (tt, s, _a) in Q_ref if tt == t})
    B = belief.shape[0]
    out = np.zeros((B, n, p))
    for b in range(B):
        for i in range(n):
            for s in states:
                w = 1.0
                for h in range(q):  # houses outside the state (inactive auxiliary ones) are known: at 0
                    for d in range(D):
                        w *= belief[b, i, h, d, s[h][d]]
                if w == 0.0:
                    continue
                idx = int(pb.index(np.array([s]))[0])
                best = tuple(int(x) for x in pb.joint[sol.policy[t, idx]])
                for a in range(p):
                    joint = best[:i] + (a,) + best[i + 1:]
                    out[b, i, a] += w * (Q_ref[t, s, joint] + (bonus if a == best[i] else 0.0))
    return out


@pytest.mark.parametrize("case", sorted(CASES))
def test_batched_planner_equals_the_loop_reference(case):
    sc, team, kw = CASES[case]
    _, Q_ref, _ = loop_reference(sc, team, **kw)
    pb = problem_for(sc, team, **kw)
    sol = solve(pb)
    tab = P.DeviationTables.build(sol)
    values = P.PlannerValues(tab)
    rng = np.random.default_rng(len(case))
    L = pb.dims[2]
    belief = _beliefs(rng, 5, team.n, sc.houses, sc.demands, L)
    theta = np.array([[np.nan] * team.n, [0.5] * team.n, [3.0] * team.n, [np.nan] * team.n, [0.0] * team.n])
    for t in range(sc.horizon):
        got = values.values(belief, t)
        want = loop_values(sc, team, kw, sol, Q_ref, belief, t)
        np.testing.assert_allclose(got, want, atol=1e-10, rtol=0)
        u = rng.random((5, team.n))
        np.testing.assert_array_equal(decide(got, theta, u), decide(want, theta, u))


def test_the_loop_reference_on_the_envs_own_beliefs():
    """Beliefs as the env makes them (messages, observations, u), a few steps into real trials."""
    sc, team, kw = CASES["rescue, 2 agents"]
    _, Q_ref, _ = loop_reference(sc, team, **kw)
    pb = problem_for(sc, team, **kw)
    sol = solve(pb)
    values = P.PlannerValues(P.DeviationTables.build(sol))
    params = env.make_params(sc, team, 6, evaluation=True)
    state = env.reset(E.trial_keys(E.EvalConfig(trials=6), 1), params)
    policy = E.learned_policy(values, E.thetas([team], 6))
    for t in range(sc.horizon):
        got = values(state)
        np.testing.assert_allclose(got, loop_values(sc, team, kw, sol, Q_ref, state.belief, t), atol=1e-10)
        state, _ = env.step(state, policy(state, t), params)


def _delta(state: env.EnvState, L: int) -> env.EnvState:
    """Every agent's belief all on the true levels."""
    n = state.belief.shape[1]
    b = np.eye(L)[state.levels]  # [B, p, D, L]
    return dataclasses.replace(state, belief=np.broadcast_to(b[:, None], (len(b), n) + b.shape[1:]).copy(),
                               belief_lm=None)


@pytest.mark.parametrize("name", ["fig4-nh1", "fig4-nh0", "firefighting-classic"])
def test_delta_beliefs_play_the_optimum(name):
    cfg = presets.get_preset(name)
    ec = E.EvalConfig(trials=200).validate(cfg.scenario)
    params = E.eval_params(cfg.scenario, [cfg.team], ec)
    policy, values = E.planner_policy(params, [cfg.team])
    sol = values.parts[0].tables.solution
    opt = OptimalPolicy(sol)
    L = params.tables.levels
    state = env.reset(E.trial_keys(ec, 1), params)
    for t in range(cfg.scenario.horizon):
        seen = _delta(state, L)
        want = opt(state, t)
        np.testing.assert_array_equal(policy(seen, t), want)
        state, _ = env.step(state, want, params)


@settings(max_examples=12, deadline=None, suppress_health_check=list(HealthCheck))
@given(scenarios(max_houses=2, max_levels=3), teams(max_agents=3), st.data())
def test_properties_on_any_small_problem(sc, team, data):
    """On any small scenario and team: the batched values equal the loop over states (beliefs with zeros),
    the table recomputed per step equals the kept one, and delta beliefs give the optimum's own action."""
    sc = ScenarioSpec(**{**sc.__dict__, "horizon": min(sc.horizon, 3)}).validate()
    team = TeamSpec(tuple(dataclasses.replace(a, theta=None) for a in team.agents)).validate()
    pb = problem_for(sc, team)
    if not pb.fits() or pb.states > 100 or len(pb.joint) > 27:
        return
    sol = solve(pb)
    kept, per_step = P.DeviationTables.build(sol), P.DeviationTables.build(sol, budget=0)
    assert kept.kept and not per_step.kept
    _, Q_ref, _ = loop_reference(sc, team)
    t = data.draw(st.integers(0, sc.horizon - 1))
    rng = np.random.default_rng(data.draw(st.integers(0, 2**32 - 1)))
    belief = _beliefs(rng, 3, team.n, sc.houses, sc.demands, pb.dims[2])
    got = P.PlannerValues(kept).values(belief, t)
    np.testing.assert_allclose(got, loop_values(sc, team, {}, sol, Q_ref, belief, t), atol=1e-9)
    np.testing.assert_array_equal(P.PlannerValues(per_step).values(belief, t), got)
    # delta beliefs on random states: each agent's argmax is its part of the optimum
    states = rng.integers(0, pb.states, 20)
    lv = np.zeros((20, sc.houses, sc.demands), dtype=np.int64)
    lv[:, : pb.dims[0]] = pb.level_table[states]
    delta = np.broadcast_to(np.eye(pb.dims[2])[lv][:, None], (20, team.n, sc.houses, sc.demands, pb.dims[2]))
    acts = P.PlannerValues(kept).values(delta, t).argmax(-1)
    np.testing.assert_array_equal(acts, pb.joint[sol.policy[t, states].astype(np.int64)])


def test_tables_read_from_the_solve_equal_a_second_pass():
    """A team not solved yet gets its tables from the solver's own backups (exact.solve's on_step); they equal
    the tables of one more backward pass over the solution's values, and the solution is the solver's."""
    from core.potential import exact

    cfg = presets.get_preset("fig4-nh2")
    params = E.eval_params(cfg.scenario, [cfg.team], E.EvalConfig(trials=4).validate(cfg.scenario))
    exact._SOLVED.clear()
    P._TABLES.clear()
    fused = P.tables_for(params)
    assert exact.is_cached(params) and fused.kept and P.tables_for(params) is fused
    sol = solve(problem_for(cfg.scenario, cfg.team))
    np.testing.assert_array_equal(fused.solution.policy, sol.policy)
    np.testing.assert_array_equal(fused.whole, P.DeviationTables.build(sol).whole)
    exact._SOLVED.clear()  # the first evaluation after the solve still reports the potential as not cached
    P._TABLES.clear()
    E._OPTIMUM_RUNS.clear()
    E._PLANNER_RUNS.clear()
    base = E.evaluate_baselines(cfg.scenario, cfg.team, E.EvalConfig(trials=4))
    assert base["optimum"].potential["cached"] is False


def test_both_ways_of_gathering_the_tables_agree(monkeypatch):
    cfg = presets.get_preset("fig4-nh2")
    pb = problem_for(cfg.scenario, cfg.team)
    sol = solve(pb)
    at_once = P.deviations(pb, sol, 5)
    monkeypatch.setattr(P, "CHUNK_BYTES", 0)  # the sorted path (the 4-house one)
    np.testing.assert_array_equal(P.deviations(pb, sol, 5), at_once)


def test_it_plays_the_same_trials_as_every_baseline(monkeypatch):
    cfg = presets.get_preset("fig4-nh1")
    seen = []
    real = E.rollout

    def spy(params, keys, policy, deadline):
        seen.append(np.array(keys))
        return real(params, keys, policy, deadline)

    monkeypatch.setattr(E, "rollout", spy)
    E._PLANNER_RUNS.clear()
    E._OPTIMUM_RUNS.clear()
    base = E.evaluate_baselines(cfg.scenario, cfg.team, E.EvalConfig(trials=64))
    assert set(base) == set(E.ALL_BASELINES) and len(seen) == len(E.ALL_BASELINES)
    for k in seen[1:]:
        np.testing.assert_array_equal(k, seen[0])
    # a trial's outcome does not depend on how many trials are played beside it
    E._PLANNER_RUNS.clear()
    few = E.evaluate_baselines(cfg.scenario, cfg.team, E.EvalConfig(trials=10, baselines=("planner",)))
    np.testing.assert_array_equal(few["planner"].score, base["planner"].score[:10])


def test_stacked_teams_give_what_each_gives_alone():
    sc = presets.get_preset("fig4-nh1").scenario
    ts = [team_of((1, 1), (3, 2), (2, 3)), team_of((2, 2), (2, 2), (2, 2)),
          TeamSpec(tuple(AgentSpec(fire=f, rescue=r, theta=th) for (f, r), th
                         in zip(((1, 1), (1, 1), (4, 4)), (5.0, None, 0.5), strict=True))).validate()]
    ec = E.EvalConfig(trials=40).validate(sc)
    params = E.eval_params(sc, ts, ec)
    policy, _ = E.planner_policy(params, ts)
    together = E.rollout(params, E.trial_keys(ec, 3), policy, sc.horizon)
    for k, t in enumerate(ts):
        one = E.eval_params(sc, [t], ec)
        alone = E.rollout(one, E.trial_keys(ec, 1), E.planner_policy(one, [t])[0], sc.horizon)
        np.testing.assert_array_equal(together.score[k * 40:(k + 1) * 40], alone.score)


def test_the_report_says_what_it_knows_and_the_fraction():
    cfg = presets.get_preset("fig4-nh0")
    base = E.evaluate_baselines(cfg.scenario, cfg.team, E.EvalConfig(trials=100))
    r = E.report(base["stay"], base)
    assert r["planner"]["method"] == "exact" and r["planner"]["knows"] == P.KNOWS
    assert r["potential"]["knows"] == P.POTENTIAL_KNOWS
    lo, hi = base["random"].score.mean(), base["planner"].score.mean()
    assert r["team"]["planner_fraction"] == pytest.approx((base["stay"].score.mean() - lo) / (hi - lo))
    assert r["baselines"]["planner"]["planner_fraction"] == pytest.approx(1.0)
    assert r["baselines"]["random"]["planner_fraction"] == pytest.approx(0.0)
    # the planner never sees the state, so it cannot beat the full-information optimum by more than noise
    assert r["baselines"]["planner"]["mean"] <= r["baselines"]["optimum"]["ci95"][1]


# ------------------------------------------------------------------ beyond the budget: the heuristic variant

def test_heuristic_variant_plays_the_heuristic_from_delta_beliefs():
    sc = dataclasses.replace(presets.get_preset("disaster-relief-aux").scenario, horizon=6).validate()
    team = presets.get_preset("disaster-relief-aux").team
    ec = E.EvalConfig(trials=12).validate(sc)
    params = E.eval_params(sc, [team], ec)
    policy, values = E.planner_policy(params, [team])
    assert values.method == "heuristic" and isinstance(values.parts[0], BeliefLookahead)
    look = LookaheadPolicy(params, values.parts[0].look.problem)
    L = params.tables.levels
    state = env.reset(E.trial_keys(ec, 1), params)
    for t in range(sc.horizon):
        want = look(state, t)
        np.testing.assert_array_equal(policy(_delta(state, L), t), want)
        state, _ = env.step(state, want, params)


def test_heuristic_variant_by_coordinate_ascent_from_delta_beliefs():
    """With too many assignments to try all, the belief look-ahead's ascent is the heuristic's ascent."""
    sc = ScenarioSpec(houses=5, horizon=4).validate()
    team = TeamSpec(tuple(AgentSpec(fire=f, rescue=r) for f, r in ((1, 2), (2, 1), (3, 3), (0, 1), (2, 2),
                                                                    (1, 0)))).validate()
    params = env.make_params(sc, team, 8, evaluation=True)
    look, mine = LookaheadPolicy(params, None), BeliefLookahead(params)
    assert not mine.small
    state = env.reset(E.trial_keys(E.EvalConfig(trials=8), 1), params)
    for t in range(sc.horizon):
        want = look(state, t)
        got = mine.values(_delta(state, params.tables.levels).belief, t).argmax(-1)
        np.testing.assert_array_equal(got, want)
        state, _ = env.step(state, want, params)


def test_heuristic_variant_is_labelled_and_ordered_sanely():
    """Inside the exact budget the heuristic planner can be set beside the exact one: both between random
    and the optimum, the heuristic labelled so in the report."""
    cfg = presets.get_preset("fig4-nh1")
    ec = E.EvalConfig(trials=300).validate(cfg.scenario)
    params = E.eval_params(cfg.scenario, [cfg.team], ec)
    heur = E.learned_policy(BeliefLookahead(params), E.thetas([cfg.team], 300))
    h = E.rollout(params, E.trial_keys(ec, 1), heur, cfg.scenario.horizon).summary()
    base = E.evaluate_baselines(cfg.scenario, cfg.team, ec)
    rand, opt = base["random"].summary(), base["optimum"].summary()
    assert rand["ci95"][1] < h["ci95"][0] and h["mean"] < opt["ci95"][1]
    aux = presets.get_preset("disaster-relief-aux")
    sc = dataclasses.replace(aux.scenario, horizon=5).validate()
    r = E.evaluate_baselines(sc, aux.team, E.EvalConfig(trials=6, baselines=("random", "planner")))
    rep = E.report(r["random"], r)
    assert rep["planner"]["method"] == "heuristic" and "heuristic" in rep["planner"]["note"]


def test_planner_respects_each_agents_theta():
    """Noisy agents sample Eq. 7 on the planner's values with the evaluation's uniforms: θ = 0 is uniform."""
    cfg = presets.get_preset("fig4-nh1")
    team = TeamSpec(tuple(dataclasses.replace(a, theta=0.0) for a in cfg.team.agents)).validate()
    ec = E.EvalConfig(trials=200, baselines=("random", "planner")).validate(cfg.scenario)
    E._PLANNER_RUNS.clear()
    base = E.evaluate_baselines(cfg.scenario, team, ec)
    rat = E.evaluate_baselines(cfg.scenario, cfg.team, ec)
    assert base["planner"].score.mean() < rat["planner"].score.mean() - 1.0
    assert abs(base["planner"].score.mean() - base["random"].score.mean()) < 1.0


def test_the_potential_report_has_the_planner_on_the_same_trials():
    """What /api/potential, a potential job and the composer's live estimate show: the potential (knows the
    state) and the planner (knows the model, decides from its own belief) on the same trials as random."""
    cfg = presets.get_preset("fig4-nh1")
    ec = E.EvalConfig(trials=60).validate(cfg.scenario)
    est = E.potential_report(cfg.scenario, cfg.team, ec)
    base = E.evaluate_baselines(cfg.scenario, cfg.team, ec)
    assert est["trials"] == 60 and est["planner"]["method"] == est["method"] == "exact"
    assert est["planner"]["mean"] == pytest.approx(base["planner"].score.mean())
    assert est["planner"]["trials"] == est["random"]["trials"] == est["simulated"]["trials"] == 60
    assert est["value"] == pytest.approx(10.5676, abs=1e-4)
    assert est["simulated"]["mean"] == pytest.approx(base["optimum"].score.mean())
    assert est["planner"]["knows"] == P.KNOWS and est["knows"] == P.POTENTIAL_KNOWS
    lo, hi = base["random"].score.mean(), base["optimum"].score.mean()
    assert est["planner"]["potential_fraction"] == pytest.approx((est["planner"]["mean"] - lo) / (hi - lo))


@pytest.mark.parametrize("shape", [(7, 3, 4, 5, 20), (40, 8, 5, 10, 330), (3, 1, 2, 1, 2)])
def test_the_leaf_kernel_equals_the_numpy_reference(shape):
    """The heuristic variant's compiled leaf values (a trie walked in lexicographic order) equal the numpy
    code's, with and without the completion part; the house maximum too."""
    from core.potential import planner_heuristic as H

    R, q, V, tau, Lf = shape
    rng = np.random.default_rng(R)
    ea, ep = rng.random((R, q, V)), rng.random((R, q, V, tau))
    kidx = np.unique(rng.integers(0, V, (Lf, q)), axis=0)
    rng.shuffle(kidx)
    for e in (ep, None):
        np.testing.assert_allclose(H._leaf_values(ea, e, H.lexicographic(kidx), 0.3),
                                   H.leaf_values_numpy(ea, e, kidx, 0.3), rtol=0, atol=1e-12)
    v = rng.random((R, len(kidx)))
    can = rng.random((2, 4, len(kidx))) < 0.4
    agent = rng.integers(0, 2, R)
    np.testing.assert_array_equal(H._house_max(v, agent, can), H.house_max_numpy(v, agent, can))
