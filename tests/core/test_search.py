"""Design search (core.experiments.search_space, core.experiments.search): enumeration against a brute
force, ranking against core.potential.exact, successive halving, candidates, Pareto front, bad input."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from core import stats
from core.evaluation.evaluate import EvalConfig, TrialResults, evaluate_baselines
from core.experiments import search
from core.experiments.search_space import SearchSpace, canonical
from core.potential import exact as potential
from core.spec.specs import ATTRIBUTES, SpecError

BASE = {"team_size": 3, "ranges": {"fire": [0, 5], "rescue": [0, 5]}, "fixed": {"sensing": 2, "comm": 2},
        "budget": {"mean": {"fire": 2, "rescue": 2}}}


def brute(space: SearchSpace) -> set:
    """Every ordered team of types, made a multiset, kept if it meets the budget (written here again)."""
    out = set()
    for team in itertools.product(space.types, repeat=space.team_size):
        sums = [sum(t[i] for t in team) for i in range(4)]
        if any(sums[ATTRIBUTES.index(a)] != round(m * space.team_size) for a, m in space.mean.items()):
            continue
        if space.cost:
            cost = sum(space.cost[a][t[ATTRIBUTES.index(a)]] for t in team for a in space.cost)
            if cost > space.total + 1e-9:
                continue
        out.add(tuple(sorted(team)))
    return out


SPACES = [
    BASE,
    {"team_size": 2, "ranges": {"fire": [0, 3], "rescue": [1, 3]}, "budget": {"mean": {"fire": 1.5}}},
    {"team_size": 3, "ranges": {"fire": [0, 2], "rescue": [0, 2], "sensing": [1, 2]}, "fixed": {"comm": 3},
     "budget": {"cost": {"fire": [0, 1, 3, 6, 10, 15], "sensing": [0, 1, 1, 2, 2, 3]}, "total": 7}},
    {"team_size": 4, "ranges": {"fire": [1, 3], "rescue": [0, 2]},
     "budget": {"mean": {"rescue": 1}, "cost": {"fire": [0, 1, 2, 3, 4, 5]}, "total": 8}},
    {"team_size": 1, "ranges": {"fire": [0, 5]}, "fixed": {"rescue": 1}, "budget": {"mean": {"fire": 3}}},
]


@pytest.mark.parametrize("d", SPACES)
def test_enumeration_equals_brute_force(d):
    space = SearchSpace.from_dict(d)
    got = list(space.enumerate())
    assert len(got) == len(set(got)) == space.count()  # each multiset once
    assert set(got) == brute(space)
    for c in got:
        assert list(c) == sorted(c) and space.admissible(c)
        assert canonical(reversed(c)) == c  # a permutation is the same composition
        if space.cost:
            assert space.cost_of(c) <= space.total + 1e-9
        for a, m in space.mean.items():
            assert sum(t[ATTRIBUTES.index(a)] for t in c) == round(m * space.team_size)


def test_the_example_space():
    space = SearchSpace.from_dict(BASE)
    assert space.count() == 109 and space.varied == ("fire", "rescue")
    assert space.rung_budgets() == [(2, 1500), (3, 3000)]
    assert (space.top, space.random, space.seeds, space.trials, space.objective) == (4, 2, 3, 1000, "score")


def test_ranking_equals_sorting_by_core_potential():
    space = SearchSpace.from_dict({"team_size": 2, "ranges": {"fire": [0, 3], "rescue": [0, 3]}, "horizon": 4,
                                   "budget": {"mean": {"fire": 1.5, "rescue": 1.5}}})
    rows, info = search.stage_one(space)
    assert info["mode"] == "enumerated" and info["admissible"] == len(rows) == space.count()
    ec = EvalConfig(trials=space.trials).validate(space.scenario)
    ref = {}
    for c in space.enumerate():
        pb = potential.problem_for(ec.scenario_for(space.scenario), space.team(c), evaluation=True)
        ref[c] = potential.solve(pb).value()
    assert [r["potential"] for r in rows] == pytest.approx([ref[r["composition"]] for r in rows], abs=1e-12)
    expect = sorted(ref, key=lambda c: (-ref[c], space.cost_of(c), c))
    assert [r["composition"] for r in rows] == expect
    assert {r["method"] for r in rows} == {"exact"}


def test_stage_one_scores_every_composition_by_its_planner_too():
    """Every row's planner score is the planner baseline's mean on `planner_trials` trials of the search's
    protocol; planner_rank sorts the rows by it; the learned score's rho against each ranking is reported."""
    space = SearchSpace.from_dict({"team_size": 2, "ranges": {"fire": [0, 3], "rescue": [0, 3]}, "horizon": 4,
                                   "budget": {"mean": {"fire": 1.5, "rescue": 1.5}}, "planner_trials": 40,
                                   "top": 3, "random": 0, "seeds": 1, "rungs": 1})
    rows, info = search.stage_one(space)
    ec = EvalConfig(trials=40, baselines=("planner",))
    for r in rows:
        want = evaluate_baselines(space.scenario, space.team(r["composition"]), ec)["planner"].score.mean()
        assert r["planner"] == pytest.approx(want) and r["planner_method"] == "exact"
    by_rank = sorted(rows, key=lambda r: r["planner_rank"])
    assert sorted(r["planner_rank"] for r in rows) == list(range(1, len(rows) + 1))
    assert all(a["planner"] >= b["planner"] for a, b in zip(by_rank, by_rank[1:], strict=False))
    assert info["planner_trials"] == 40 and info["planner_methods"] == ["exact"]
    assert -1 <= info["spearman_potential_planner"] <= 1
    sel = search.select(space, rows)
    hist = search.halving(space, [c for c, _ in sel], lambda r, s, e, comps: {
        c: [_trials(float(k))] for k, c in enumerate(comps)})
    res = search.results(space, rows, sel, hist, info)
    assert res["ranked"][0]["planner"] == rows[0]["planner"] and res["ranked"][0]["planner_rank"]
    sc = res["scatter"]
    assert {"spearman_planner", "p_value_planner"} <= set(sc) and all("planner" in q for q in sc["points"])
    want, _ = stats.rank_correlation([q["planner"] for q in sc["points"]], [q["score"] for q in sc["points"]])
    assert sc["spearman_planner"] == pytest.approx(want)


def _trials(score: float, n: int = 4) -> TrialResults:
    return TrialResults(np.full(n, score), np.full(n, 3), np.zeros(n, dtype=bool))


@pytest.mark.parametrize("seed", range(5))
def test_halving_keeps_the_best(seed):
    space = SearchSpace.from_dict({**BASE, "rungs": 3, "eta": 2, "seeds": 4, "episodes": 400})
    cands = list(space.enumerate())[:9]
    rng = np.random.default_rng(seed)
    quality = {c: float(q) for c, q in zip(cands, rng.permutation(len(cands)), strict=True)}
    calls = []

    def train(r, seeds, episodes, comps):
        calls.append((r, seeds, episodes, list(comps)))
        # the learned score: the candidate's quality plus a rung's noise that keeps the order
        return {c: [_trials(quality[c] + 0.01 * r + 0.001 * s) for s in range(seeds)] for c in comps}

    hist = search.halving(space, cands, train)
    assert [(r, s, e, len(c)) for r, s, e, c in calls] == [(0, 1, 100, 9), (1, 2, 200, 4), (2, 4, 400, 2)]
    best = max(cands, key=quality.get)
    assert len(hist[best]) == 3
    for r in range(2):  # the ones going on are exactly the best n // eta of the rung
        at = [c for c in cands if len(hist[c]) > r]
        on = {c for c in cands if len(hist[c]) > r + 1}
        assert on == set(sorted(at, key=quality.get, reverse=True)[: max(1, len(at) // 2)])
    m = hist[best][-1]
    assert m["seeds"] == 4 and m["score"] == pytest.approx(quality[best] + 0.02 + 0.0015)
    assert m["score_ci95"][0] < m["score"] < m["score_ci95"][1]


def test_candidates_top_and_random():
    space = SearchSpace.from_dict({**BASE, "top": 3, "random": 2, "seed": 7})
    rows = [{"composition": c, "potential": -i, "cost": 0.0} for i, c in enumerate(space.enumerate())]
    sel = search.select(space, rows)
    assert [c for c, w in sel if w == "top"] == [r["composition"] for r in rows[:3]]
    rand = [c for c, w in sel if w == "random"]
    assert len(rand) == 2 and not set(rand) & {r["composition"] for r in rows[:3]}
    assert sel == search.select(space, rows)  # seeded


def test_pareto_front_against_a_brute_force():
    rng = np.random.default_rng(3)
    pts = [tuple(p) for p in rng.integers(0, 4, size=(30, 3)).astype(float)]
    got = search.pareto(pts, (1, -1, -1))
    for i, p in enumerate(pts):
        dominated = any(q[0] >= p[0] and q[1] <= p[1] and q[2] <= p[2] and q != p for q in pts)
        assert got[i] == (not dominated)


def test_a_large_space_is_sampled():
    d = {"team_size": 3, "ranges": {"fire": [0, 5], "rescue": [0, 5]}, "horizon": 2, "enumerate_max": 20,
         "samples": 6, "budget": {"mean": {"fire": 2, "rescue": 2}}}
    space = SearchSpace.from_dict(d)
    rows, info = search.stage_one(space)
    assert info["mode"] == "sampled" and info["admissible_more_than"] == 20
    comps = [r["composition"] for r in rows]
    assert len(comps) == len(set(comps)) == 6 and all(space.admissible(c) for c in comps)
    pots = [r["potential"] for r in rows]
    assert pots == sorted(pots, reverse=True)
    multi = SearchSpace.from_dict({**d, "objective": "score_cost"})
    assert search.stage_one(multi)[1]["ranked"] == 6


def test_theta_goes_to_the_lowest_agents():
    space = SearchSpace.from_dict({**BASE, "decision": {"theta": 5.0, "theta_agents": 1, "b_th": 0.8}})
    c = next(space.enumerate())
    team = space.team(c)
    assert [a.theta for a in team.agents] == [5.0, None, None]
    assert all(a.b_th == 0.8 for a in team.agents) and team.agents[0].capabilities == c[0]


@pytest.mark.parametrize("change,field", [
    ({"colour": 1}, "colour"),
    ({"team_size": 0}, "team_size"),
    ({"team_size": 17}, "team_size"),
    ({"ranges": {"fire": [0, 6]}}, "ranges.fire[1]"),
    ({"ranges": {"fire": [4, 2]}}, "ranges.fire"),
    ({"ranges": {"fire": [0, 5]}, "fixed": {"fire": 2}}, "fixed.fire"),
    ({"fixed": {"sight": 2}}, "fixed.sight"),
    ({"budget": {"mean": {"fire": 2.2}}}, "budget.mean.fire"),
    ({"budget": {"mean": {"fire": 6}}}, "budget.mean.fire"),
    ({"budget": {"mean": {"fire": 0}}, "ranges": {"fire": [1, 5], "rescue": [0, 5]}}, "budget"),
    ({"budget": {"cost": {"fire": [1] * 6}, "total": 2}}, "budget"),
    ({"budget": {"cost": {"fire": [1] * 5}, "total": 2}}, "budget.cost.fire"),
    ({"budget": {"cost": {"fire": [1] * 6}}}, "budget.total"),
    ({"budget": {}}, "budget"),
    ({"budget": {"mean": {"fire": 2}, "extra": 1}}, "budget.extra"),
    ({"top": 0}, "top"),
    ({"eta": 5}, "eta"),
    ({"objective": "speed"}, "objective"),
    ({"preset": "nope"}, "preset"),
    ({"decision": {"theta_agents": 4}}, "decision.theta_agents"),
    ({"decision": {"b_th": 0}}, "decision.b_th"),
    ({"horizon": 0}, "horizon"),
])
def test_bad_input_names_the_field(change, field):
    d = {**BASE, **change}
    if "budget" in change and change["budget"] and "mean" not in change["budget"] and "ranges" not in change:
        d["ranges"] = {"fire": [0, 5], "rescue": [0, 5]}
    with pytest.raises(SpecError) as e:
        SearchSpace.from_dict(d)
    assert e.value.field == field, str(e.value)
    assert "\n" not in str(e.value)


def test_required_fields():
    for k in ("team_size", "budget"):
        with pytest.raises(SpecError) as e:
            SearchSpace.from_dict({x: v for x, v in BASE.items() if x != k})
        assert e.value.field == k


def test_beyond_the_exact_budget_the_heuristic_is_labelled():
    # 3^8 joint actions: more than the exact solver enumerates
    space = SearchSpace.from_dict({"team_size": 8, "ranges": {"fire": [1, 2]}, "fixed": {"rescue": 2},
                                   "budget": {"mean": {"fire": 1.5}}, "horizon": 2, "potential_trials": 10})
    rows, info = search.stage_one(space)
    assert len(rows) == 1 and info["methods"] == ["heuristic"] and info["planner_methods"] == ["heuristic"]
    assert rows[0]["method"] == "heuristic" and len(rows[0]["potential_ci95"]) == 2
    assert rows[0]["planner_method"] == "heuristic" and rows[0]["planner_rank"] == 1


def test_results_are_strict_json():
    import json

    space = SearchSpace.from_dict({"team_size": 2, "ranges": {"fire": [0, 3], "rescue": [0, 3]}, "horizon": 3,
                                   "budget": {"mean": {"fire": 1.5, "rescue": 1.5}}, "top": 2, "random": 0,
                                   "seeds": 1, "rungs": 1})
    rows, info = search.stage_one(space)
    sel = search.select(space, rows)
    hist = search.halving(space, [c for c, _ in sel], lambda r, s, e, comps: {c: [_trials(1.0, 1)] for c in comps})
    res = search.results(space, rows, sel, hist, info)
    json.dumps(res, allow_nan=False)  # one trial: its interval does not exist, and is null
    assert res["ranked"][0]["score_ci95"] is None and res["scatter"]["spearman"] is None
