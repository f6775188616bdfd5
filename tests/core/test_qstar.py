"""core.potential.qstar: Q*_t(s, (a, π*_{-i}(s))) per agent and house at true states, held to the loop
reference's Q over explicit joint actions (tests/core/test_potential.py) and to the solver's full backup;
the optimum's own choice gives V*_t; stacked teams give what each gives alone."""

import itertools

import numpy as np
import pytest
from core_strategies import scenarios, teams
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from test_potential import CASES, loop_reference, team_of

from core.potential.exact import problem_for, solve
from core.potential.qstar import QStar, deviation_q
from core.spec import presets
from core.spec.specs import ScenarioSpec


def _levels_of(pb, states):
    q, D = pb.dims[:2]
    lv = np.zeros((len(states), pb.scenario.houses, D), dtype=np.int64)
    lv[:, :q] = pb.level_table[states]
    return lv


@pytest.mark.parametrize("case", sorted(CASES))
def test_deviations_equal_the_loop_reference(case):
    sc, team, kw = CASES[case]
    _, Q_ref, _ = loop_reference(sc, team, **kw)
    pb = problem_for(sc, team, **kw)
    sol = solve(pb)
    p, n = sc.houses, team.n
    states = np.arange(pb.states)
    lv = _levels_of(pb, states)
    per_house = lv.tolist()
    for t in range(sc.horizon):
        got = deviation_q(sol, t, lv)  # [S, n, p]
        for si in states[:: max(1, len(states) // 200)]:
            s = tuple(tuple(x) for x in per_house[si])
            best = tuple(int(x) for x in pb.joint[sol.policy[t, si]])
            for i, a in itertools.product(range(n), range(p)):
                joint = best[:i] + (a,) + best[i + 1:]
                assert abs(got[si, i, a] - Q_ref[t, s, joint]) < 1e-10, (t, s, i, a)


def test_the_optimums_own_house_gives_its_value_and_no_deviation_beats_it():
    cfg = presets.get_preset("fig4-nh1")
    pb = problem_for(cfg.scenario, cfg.team)
    sol = solve(pb)
    rng = np.random.default_rng(0)
    states = rng.integers(0, pb.states, 500)
    lv = _levels_of(pb, states)
    for t in (0, 7, cfg.scenario.horizon - 1):
        dq = deviation_q(sol, t, lv)
        own = pb.joint[sol.policy[t, states].astype(np.int64)]  # [B, n]
        at_own = np.take_along_axis(dq, own[..., None], -1)[..., 0]
        np.testing.assert_allclose(at_own, sol.values[t, states][:, None].repeat(3, 1), atol=1e-12)
        assert (dq <= sol.values[t, states][:, None, None] + 1e-12).all()


@settings(max_examples=15, deadline=None, suppress_health_check=list(HealthCheck))
@given(scenarios(max_houses=3, max_levels=3), teams(max_agents=3), st.data())
def test_deviations_equal_the_full_backup(sc, team, data):
    sc = ScenarioSpec(**{**sc.__dict__, "horizon": min(sc.horizon, 3)}).validate()
    pb = problem_for(sc, team)
    if not pb.fits():
        return
    sol = solve(pb)
    t = data.draw(st.integers(0, sc.horizon - 1))
    leaves = dict(pb.backup(pb.target(sol.values[t + 1], t)))  # leaf -> Q [S]
    _, _, leaf_of = pb.leaves
    states = np.arange(pb.states)
    got = deviation_q(sol, t, _levels_of(pb, states))
    best = pb.joint[sol.policy[t].astype(np.int64)]  # [S, n]
    for i, a in itertools.product(range(team.n), range(sc.houses)):
        joint = best.copy()
        joint[:, i] = a
        j = np.ravel_multi_index(tuple(joint.T), (sc.houses,) * team.n)
        want = np.array([leaves[leaf_of[x]][s] for s, x in zip(states, j, strict=True)])
        np.testing.assert_allclose(got[:, i, a], want, atol=1e-12)


def test_stacked_teams_give_what_each_gives_alone():
    sc = presets.get_preset("fig4-nh1").scenario
    sols = [solve(problem_for(sc, team_of(*caps))) for caps in (((1, 1), (3, 2), (2, 3)), ((2, 2),) * 3,
                                                                  ((1, 1), (1, 1), (4, 4)))]
    pb = sols[0].problem
    rng = np.random.default_rng(1)
    lv = _levels_of(pb, rng.integers(0, pb.states, 90))
    run = np.repeat(np.arange(3), 30)
    got = QStar(tuple(sols)).deviation(4, lv, run)
    for k in range(3):
        np.testing.assert_array_equal(got[run == k], deviation_q(sols[k], 4, lv[run == k]))
