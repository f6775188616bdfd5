"""The exact centralised optimum (core.potential.exact) held to a plain loop reference, to its own
simulation through core.model.env, to every baseline htlab runs and to MADP's Dec-POMDP optima."""

import dataclasses
import itertools

import numpy as np
import pytest
from core_strategies import scenarios, teams
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from core.evaluation.evaluate import EvalConfig, baseline_policy, eval_params, rollout, trial_keys
from core.model.reference import reference_system_reward, reference_transition_probs
from core.model.tables import FIRE, build_tables
from core.potential.exact import OptimalPolicy, Problem, problem_for, solve
from core.potential.fixed import evaluate
from core.potential.sharing import Sharing, first_decision
from core.spec import presets
from core.spec.specs import AgentSpec, ScenarioSpec, TeamSpec, TransitionParams


def team_of(*caps) -> TeamSpec:
    return TeamSpec(tuple(AgentSpec(fire=f, rescue=r) for f, r in caps)).validate()


def loop_reference(scenario, team, *, evaluation=True, heavy=None, auxiliary=None, sudden_event=None):
    """Backward induction over explicit joint states and joint actions, one at a time, from
    core.model.reference's transition probabilities and system reward. Returns ({state: V_0}, {(t, state,
    action): Q}, {state: b0})."""
    sc = scenario.validate()
    p, D, n = sc.houses, sc.demands, team.n
    tables = build_tables(sc, n, heavy)
    L = tables.levels
    caps = [(a.fire, a.rescue)[:D] for a in team.agents]
    aux_active = (evaluation if auxiliary is None else auxiliary) and sc.auxiliary > 0
    event = sudden_event if sudden_event is not None else (sc.sudden_event if evaluation else None)
    per_house = []
    for h in range(p):
        if h >= sc.regular and not aux_active:
            per_house.append([(0,) * D])
        else:
            per_house.append(list(itertools.product(range(L), repeat=D)))
    states = list(itertools.product(*per_house))
    actions = list(itertools.product(range(p), repeat=n))
    V = {s: 0.0 for s in states}
    Q = {}
    for t in reversed(range(sc.horizon)):
        new = {}
        for s in states:
            best = -np.inf
            for a in actions:
                probs = reference_transition_probs(np.array(s), a, caps, tables, sc, aux_active)
                q = 0.0
                for s2 in states:
                    pr = 1.0
                    for h in range(p):
                        for d in range(D):
                            pr *= probs[h, d, s2[h][d]]
                    if pr == 0.0:
                        continue
                    lv = [list(x) for x in s2]
                    if event is not None and t + 1 == event:
                        for h in range(p):
                            if h < sc.regular or aux_active:
                                lv[h][FIRE] = L - 1
                    s3 = tuple(tuple(x) for x in lv)
                    q += pr * (reference_system_reward(np.array(s3), sc) + sc.discount * V[s3])
                Q[t, s, a] = q
                best = max(best, q)
            new[s] = best
        V = new
    b0 = {}
    for s in states:
        w = 1.0
        for h in range(p):
            for d in range(D):
                if h < sc.regular:
                    w *= tables.initial[d, s[h][d]]
                else:
                    w *= 1.0 if (s[h][d] == (L - 1 if aux_active else 0)) else 0.0
        b0[s] = w
    return V, Q, b0


SMALL = ScenarioSpec(houses=2, levels=3, rescue=True, horizon=4, discount=0.9)
CASES = {
    "rescue, 2 agents": (SMALL, team_of((1, 2), (2, 0)), {}),
    "fire only, 1 agent, negative_fire": (
        dataclasses.replace(SMALL, rescue=False, system_reward="negative_fire", horizon=5), team_of((1, 0)), {}),
    "sudden event at step 2": (dataclasses.replace(SMALL, sudden_event=2), team_of((2, 1), (1, 1)), {}),
    "heavy start, w = 0": (dataclasses.replace(SMALL, system_w=0.0), team_of((1, 1), (3, 3)), {"heavy": True}),
    "auxiliary active": (ScenarioSpec(houses=3, auxiliary=1, levels=2, horizon=3), team_of((1, 1), (0, 2)), {}),
    "auxiliary held at 0 (training)": (
        ScenarioSpec(houses=3, auxiliary=1, levels=2, horizon=3), team_of((1, 1), (0, 2)), {"evaluation": False}),
    "extinguish, 3 houses": (
        ScenarioSpec(houses=3, levels=3, rescue=False, horizon=3, discount=1.0, system_reward="negative_fire",
                     transition=TransitionParams(effect_neighbour=0.6, effect_alone=1.0, level_exponent=0.0,
                                                 extinguish_capability=2)), team_of((1, 0), (1, 0)), {}),
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_batched_optimum_equals_the_loop_reference(case):
    sc, team, kw = CASES[case]
    V_ref, Q_ref, b0_ref = loop_reference(sc, team, **kw)
    pb = problem_for(sc, team, **kw)
    sol = solve(pb)
    for s, v in V_ref.items():
        idx = int(pb.index(np.array([s]))[0])
        assert abs(sol.V0[idx] - v) < 1e-10, (s, sol.V0[idx], v)
        assert abs(pb.initial(kw.get("heavy"))[idx] - b0_ref[s]) < 1e-12
    assert sol.value(kw.get("heavy")) == pytest.approx(sum(b0_ref[s] * V_ref[s] for s in V_ref), abs=1e-10)
    # The policy's action at every (t, s) is optimal: its Q is the reference's max over actions.
    for t, s, _a in list(Q_ref)[:: max(1, len(Q_ref) // 3000)]:
        idx = int(pb.index(np.array([s]))[0])
        chosen = tuple(int(x) for x in pb.joint[sol.policy[t, idx]])
        best = max(Q_ref[t, s, b] for b in itertools.product(range(sc.houses), repeat=team.n))
        assert abs(Q_ref[t, s, chosen] - best) < 1e-10


@pytest.mark.parametrize("case", sorted(CASES))
def test_policy_evaluation_of_the_optimum_is_its_value(case):
    sc, team, kw = CASES[case]
    pb = problem_for(sc, team, **kw)
    sol = solve(pb)
    np.testing.assert_allclose(evaluate(pb, sol.policy).V0, sol.V0, atol=1e-10)


@pytest.mark.parametrize("name, overrides, heavy", [
    ("fig4-nh1", {}, False),
    ("fig4-nh0", {}, True),
    ("disaster-relief", {"sudden_event": 5, "horizon": 12, "houses": 3, "auxiliary": 1}, False),
])
def test_value_equals_its_own_simulation_and_no_baseline_beats_it(name, overrides, heavy):
    p = presets.get_preset(name)
    sc = dataclasses.replace(p.scenario, **overrides).validate()
    cfg = EvalConfig(trials=3000, heavy=heavy).validate(sc)
    params = eval_params(sc, [p.team], cfg)
    pb = Problem(params)
    sol = solve(pb)
    value = sol.value(heavy or None)
    keys = trial_keys(cfg, 1)
    sim = rollout(params, keys, OptimalPolicy(sol), sc.horizon).summary()
    assert sim["ci95"][0] <= value <= sim["ci95"][1], (sim, value)
    for b in ("random", "stay", "worst"):
        s = rollout(params, keys, baseline_policy(b, params), sc.horizon).summary()
        assert s["ci95"][0] <= value, (b, s["mean"], value)


def test_the_sanity_numbers_of_issue_12():
    """disaster-relief, h 30, γ 0.95, system_w 0.4: the values the issue measured."""
    got = {}
    for name in ("fig4-nh0", "fig4-nh1", "fig4-nh2"):
        p = presets.get_preset(name)
        sol = solve(problem_for(p.scenario, p.team))
        got[name] = round(sol.value(), 2)
        if name == "fig4-nh0":
            assert round(sol.value(True), 2) == 6.27
            assert evaluate(sol.problem, np.array([0, 1, 2])).value() == pytest.approx(9.433, abs=5e-4)
    assert got == {"fig4-nh0": 10.10, "fig4-nh1": 10.57, "fig4-nh2": 10.41}


def test_policy_evaluation_of_stay_and_random_equals_their_simulation():
    p = presets.get_preset("fig4-nh2")
    cfg = EvalConfig(trials=3000).validate(p.scenario)
    params = eval_params(p.scenario, [p.team], cfg)
    pb = Problem(params)
    keys = trial_keys(cfg, 1)
    for name, policy in (("stay", np.arange(3) % 3), ("random", "random")):
        exact = evaluate(pb, policy).value()
        s = rollout(params, keys, baseline_policy(name, params), p.scenario.horizon).summary()
        assert s["ci95"][0] <= exact <= s["ci95"][1], (name, exact, s)


MADP_OPTIMAL = {2: -4.383496, 3: -5.736969, 4: -6.578834, 5: -7.069874}


@pytest.mark.parametrize("horizon", sorted(MADP_OPTIMAL))
def test_firefighting_classic_full_information_is_at_least_the_dec_pomdp_optimum(horizon):
    p = presets.get_preset("firefighting-classic")
    sc = dataclasses.replace(p.scenario, horizon=horizon).validate()
    pb = problem_for(sc, p.team)
    v = solve(pb).value()
    assert v >= MADP_OPTIMAL[horizon] - 1e-9
    assert evaluate(pb, np.array([0, 1])).value() < MADP_OPTIMAL[horizon]  # stay is below both


small = settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])


@small
@given(scenarios(max_houses=3, max_levels=3), teams(max_agents=2), st.integers(1, 4), st.booleans())
def test_value_is_monotone_in_the_horizon_with_nonnegative_rewards(sc, team, h, heavy):
    sc = dataclasses.replace(sc, system_reward="completion", horizon=h, sudden_event=None).validate()
    longer = dataclasses.replace(sc, horizon=h + 1).validate()
    a = solve(problem_for(sc, team, heavy=heavy)).V0
    b = solve(problem_for(longer, team, heavy=heavy)).V0
    assert (b >= a - 1e-12).all()


@small
@given(scenarios(max_houses=3, max_levels=3), teams(max_agents=2), st.integers(1, 4), st.data())
def test_no_fixed_policy_beats_the_optimum_in_any_state(sc, team, h, data):
    sc = dataclasses.replace(sc, horizon=h, sudden_event=None).validate()
    pb = problem_for(sc, team)
    best = solve(pb).V0
    fixed = np.array(data.draw(st.lists(st.integers(0, sc.houses - 1), min_size=team.n, max_size=team.n)))
    table = data.draw(st.integers(0, 2**32 - 1))
    random_table = np.random.default_rng(table).integers(0, len(pb.joint), (h, pb.states))
    for policy in (fixed, "random", random_table):
        assert (best + 1e-10 >= evaluate(pb, policy).V0).all()


def test_sharing_counts_houses_with_two_or_more_agents():
    levels = np.array([[[3, 0], [0, 0], [1, 4]], [[2, 2], [0, 0], [0, 0]]])  # [N=2, p=3, D=2]
    actions = np.array([[0, 0, 2], [0, 1, 2]])
    counter = Sharing(3, 5)
    counter.add(levels[:1], actions[:1])
    counter.add(levels[1:], actions[1:])
    s = counter.result()
    assert s["shared"] == 0.5
    # worst levels: trial 0 (3, 0, 4), trial 1 (2, 0, 0): only the level-3 house was shared
    assert s["by_level"] == [0.0, None, 0.0, 1.0, 0.0]


@given(st.integers(1, 20000), st.integers(0, 2**32 - 1))
def test_sharing_is_a_probability_whatever_the_weights_sum_to(n, seed):
    """Weighted by a distribution over states (b0, tens of thousands of tiny weights), the shared mass is at
    most the whole: with every decision crowded it is exactly 1 (a dot product summed in another order
    than the total gave 1.0000000000000107 on one CPU), and every level's share is within [0, 1]."""
    rng = np.random.default_rng(seed)
    w = rng.random(n) ** 8
    w /= w.sum()
    levels = rng.integers(0, 5, (n, 3, 2))
    for actions in (np.zeros((n, 2), dtype=np.int64), rng.integers(0, 3, (n, 2))):
        counter = Sharing(3, 5)
        counter.add(levels, actions, w)
        s = counter.result()
        assert 0.0 <= s["shared"] <= 1.0
        assert all(v is None or 0.0 <= v <= 1.0 for v in s["by_level"])
        if not actions.any():
            assert s["shared"] == 1.0


def test_first_decision_shares_only_when_every_optimal_action_does():
    # One agent: never two at a house. Two agents on an all-0 start: nothing to do, so no sharing.
    sc = dataclasses.replace(SMALL, horizon=3)
    assert first_decision(solve(problem_for(sc, team_of((1, 1))))) ["shared"] == 0.0
    sol = solve(problem_for(sc, team_of((1, 1), (1, 1))))
    zero = int(sol.problem.index(np.zeros((1, 2, 2), int))[0])
    a = sol.problem.joint[sol.policy[0, zero]]
    assert a[0] != a[1]


def test_simulation_matches_the_value_of_its_own_initial_states():
    """Sharper than the CI of the mean: the initial states' sampling noise taken out, each trial's
    score minus V_0(its initial state) has mean 0 (within its 95% CI)."""
    from core.model import env

    p = presets.get_preset("firefighting-classic")
    for h in (3, 10):
        sc = dataclasses.replace(p.scenario, horizon=h).validate()
        cfg = EvalConfig(trials=20000, seed=5).validate(sc)
        params = eval_params(sc, [p.team], cfg)
        keys = trial_keys(cfg, 1)
        sol = solve(Problem(params))
        start = sol.V0[sol.problem.index(env.reset(keys, params).levels)]
        resid = rollout(params, keys, OptimalPolicy(sol), h).score - start
        assert abs(resid.mean()) <= 1.96 * resid.std(ddof=1) / np.sqrt(len(resid)), (h, resid.mean())


@pytest.mark.parametrize("exhaustive", [True, False])
def test_the_heuristic_never_beats_the_optimum_beyond_noise(exhaustive):
    from core.potential.exact import heuristic_problem
    from core.potential.heuristic import LookaheadPolicy

    for name, overrides in (("fig4-nh2", {"horizon": 15, "sudden_event": 6}), ("firefighting-classic", {})):
        p = presets.get_preset(name)
        sc = dataclasses.replace(p.scenario, **overrides).validate()
        cfg = EvalConfig(trials=1000).validate(sc)
        params = eval_params(sc, [p.team], cfg)
        value = solve(Problem(params)).value()
        policy = LookaheadPolicy(params, heuristic_problem(params) if exhaustive else None)
        s = rollout(params, trial_keys(cfg, 1), policy, sc.horizon).summary()
        rand = rollout(params, trial_keys(cfg, 1), baseline_policy("random", params), sc.horizon).summary()
        assert s["ci95"][0] <= value, (name, s["mean"], value)
        assert s["mean"] > rand["ci95"][1], (name, s["mean"], rand["mean"])  # and it is a policy worth having
