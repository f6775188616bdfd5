"""`firefighting-classic` held against the benchmark's published optimal values.

Optimal values of MADP's FireFighting (3 houses, 3 fire levels, 2 agents, uniform
initial state), as published for GMAA*-ICE (Spaan, Oliehoek & Amato, IJCAI 2011).
No policy can beat them on the exact model; a model that came out easier than
MADP's would let a simple policy do so. The stay policy comes within 4% at h = 2,
so the bound is not loose."""

import dataclasses

import pytest

from core.evaluation.evaluate import EvalConfig, evaluate_baselines
from core.model.policies import BASELINES
from core.spec import presets

OPTIMAL = {2: -4.383496, 3: -5.736969, 4: -6.578834, 5: -7.069874}


@pytest.mark.parametrize("horizon", sorted(OPTIMAL))
def test_no_baseline_beats_the_published_optimum(horizon):
    p = presets.get_preset("firefighting-classic")
    sc = dataclasses.replace(p.scenario, horizon=horizon).validate()
    # the decentralised ones, the planner among them (each agent from its own belief); the full-information
    # optimum may beat a Dec-POMDP optimum
    decentralised = (*BASELINES, "planner")
    for name, res in evaluate_baselines(sc, p.team, EvalConfig(trials=20000, baselines=decentralised)).items():
        s = res.summary()
        assert s["ci95"][0] <= OPTIMAL[horizon], (name, s["mean"], OPTIMAL[horizon])
    stay = evaluate_baselines(sc, p.team, EvalConfig(trials=20000, baselines=("stay",)))["stay"].summary()
    if horizon == 2:
        assert stay["mean"] > 1.04 * OPTIMAL[2]  # within 4% of optimal: the comparison has teeth
