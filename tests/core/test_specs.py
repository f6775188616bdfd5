"""Specs: validation names the field and its range; valid specs round-trip through dicts."""

from __future__ import annotations

import numpy as np
import pytest
from core_strategies import agents, scenarios, teams
from hypothesis import given, settings
from hypothesis import strategies as st

from core.spec.presets import PRESETS, SCENARIOS
from core.spec.specs import (
    AgentSpec,
    ScenarioSpec,
    SpecError,
    TeamSpec,
    agent_from_dict,
    scenario_from_dict,
    team_from_dict,
    to_dict,
)


@pytest.mark.parametrize(
    ("data", "field", "range_text"),
    [
        ({"fire": 6}, "agent.fire", "0..5"),
        ({"rescue": -1}, "agent.rescue", "0..5"),
        ({"sensing": 2.5}, "agent.sensing", "0..5"),
        ({"comm": "high"}, "agent.comm", "0..5"),
        ({"b_th": 0}, "agent.b_th", "(0.0, 1.0]"),
        ({"b_th": 1.01}, "agent.b_th", "(0.0, 1.0]"),
        ({"w": 1.5}, "agent.w", "[0.0, 1.0]"),
        ({"w": -0.1}, "agent.w", "[0.0, 1.0]"),
        ({"theta": -1}, "agent.theta", "[0.0, 1000000.0]"),
        ({"theta": float("nan")}, "agent.theta", "[0.0, 1000000.0]"),
        ({"u": -0.5}, "agent.u", "[0.0, 100.0]"),
        ({"u": float("inf")}, "agent.u", "[0.0, 100.0]"),
        ({"fire": True}, "agent.fire", "0..5"),
        ({"speed": 3}, "agent.speed", "unknown field"),
    ],
)
def test_bad_agent_names_field_and_range(data, field, range_text):
    with pytest.raises(SpecError) as e:
        agent_from_dict(data)
    assert e.value.field == field
    assert str(e.value).startswith(field + ":")
    assert range_text in str(e.value)


@pytest.mark.parametrize(
    ("data", "field", "text"),
    [
        ({"houses": 0}, "scenario.houses", "1..32"),
        ({"houses": 3, "auxiliary": 3}, "scenario.auxiliary", "0..2"),
        ({"levels": 1}, "scenario.levels", "2..10"),
        ({"horizon": 0}, "scenario.horizon", "1..500"),
        ({"discount": 1.5}, "scenario.discount", "[0.0, 1.0]"),
        ({"initial": "light"}, "scenario.initial", "random, heavy"),
        ({"horizon": 10, "sudden_event": 11}, "scenario.sudden_event", "1..10"),
        ({"system_reward": "money"}, "scenario.system_reward", "completion"),
        ({"transition": {"spread_neighbour": 2}}, "scenario.transition.spread_neighbour", "[0.0, 1.0]"),
        ({"transition": {"level_exponent": 5}}, "scenario.transition.level_exponent", "[0.0, 4.0]"),
        ({"transition": {"extinguish_capability": 0}}, "scenario.transition.extinguish_capability", "1..200"),
        ({"transition": {"wind": 1}}, "scenario.transition.wind", "unknown field"),
        ({"observation": {"base_accuracy": 0.9, "accuracy_slope": 0.1}}, "scenario.observation.accuracy_slope",
         "<= 1"),
        ({"observation": {"model": "radar"}}, "scenario.observation.model", "levels, flames"),
        ({"observation": {"model": "flames"}}, "scenario.observation.model", "rescue"),
        ({"comm": {"channel": "mesh"}}, "scenario.comm.channel", "all, none, ring"),
        ({"comm": {"corrupt_share": -1}}, "scenario.comm.corrupt_share", "[0.0, 1.0]"),
        ({"comm": 3}, "scenario.comm", "must be an object"),
        ({"weather": "rain"}, "scenario.weather", "unknown field"),
    ],
)
def test_bad_scenario_names_field_and_range(data, field, text):
    with pytest.raises(SpecError) as e:
        scenario_from_dict(data)
    assert e.value.field == field
    assert text in str(e.value)


def test_bad_team():
    with pytest.raises(SpecError, match=r"^team.agents: must list 1..16 agents"):
        team_from_dict([])
    with pytest.raises(SpecError, match=r"1..16 agents, got 17"):
        team_from_dict([{}] * 17)
    with pytest.raises(SpecError) as e:
        team_from_dict([{}, {"fire": 7}])
    assert e.value.field == "team.agents[1].fire"
    with pytest.raises(SpecError, match="^team: must be an object"):
        team_from_dict("three agents")


def test_spec_error_is_value_error_and_numpy_scalars_are_accepted():
    assert issubclass(SpecError, ValueError)
    a = agent_from_dict({"fire": np.int64(3), "b_th": np.float32(0.5), "sensing": np.uint8(1)})
    assert (a.fire, a.sensing) == (3, 1) and isinstance(a.fire, int)
    assert scenario_from_dict({"houses": np.int32(4)}).houses == 4


def test_non_string_unknown_key_still_spec_error():
    with pytest.raises(SpecError, match="unknown field"):
        agent_from_dict({1: 2, "x": 3})


garbage = st.one_of(
    st.none(), st.booleans(), st.integers(-10**6, 10**6), st.floats(allow_nan=True, allow_infinity=True),
    st.text(max_size=5), st.lists(st.integers(), max_size=3), st.dictionaries(st.text(max_size=3), st.integers(),
                                                                              max_size=2),
)


@settings(max_examples=150, deadline=None)
@given(field=st.sampled_from(["fire", "rescue", "sensing", "comm", "theta", "b_th", "u", "w", "name"]), value=garbage)
def test_any_agent_value_validates_or_raises_spec_error(field, value):
    try:
        a = agent_from_dict({field: value})
    except SpecError as e:
        assert e.field == f"agent.{field}"
    else:
        assert agent_from_dict(to_dict(a)) == a


@settings(max_examples=150, deadline=None)
@given(field=st.sampled_from(["houses", "auxiliary", "levels", "rescue", "horizon", "discount", "initial",
                              "sudden_event", "deadline", "system_reward", "system_w", "transition",
                              "observation", "comm", "name"]), value=garbage)
def test_any_scenario_value_validates_or_raises_spec_error(field, value):
    try:
        s = scenario_from_dict({field: value})
    except SpecError as e:
        assert e.field.startswith(f"scenario.{field}")
    else:
        assert scenario_from_dict(to_dict(s)) == s


@settings(max_examples=60, deadline=None)
@given(s=scenarios(), t=teams())
def test_valid_specs_round_trip(s, t):
    assert scenario_from_dict(to_dict(s)) == s
    assert team_from_dict(to_dict(t)) == t
    assert s.validate() == s and t.validate() == t


@settings(max_examples=40, deadline=None)
@given(a=agents())
def test_agent_properties(a):
    assert a.capabilities == (a.fire, a.rescue, a.sensing, a.comm)
    assert a.rational == (a.theta is None)


def test_presets_are_valid_and_round_trip():
    for s in SCENARIOS.values():
        assert scenario_from_dict(to_dict(s)) == s
    for p in PRESETS.values():
        assert team_from_dict(to_dict(p.team)) == p.team
        assert p.reward in ("belief", "system")


def test_defaults_and_derived():
    s = ScenarioSpec().validate()
    assert (s.houses, s.levels, s.demands, s.regular) == (3, 5, 2, 3)
    t = TeamSpec((AgentSpec(fire=1), AgentSpec(fire=3))).validate()
    assert t.n == 2 and t.mean_capabilities()["fire"] == 2.0 and not t.homogeneous
    assert TeamSpec((AgentSpec(), AgentSpec())).validate().homogeneous
    assert AgentSpec().validate().w == 0.4  # 75 % of tasks done -> 0.4 * 0.75 = 30 % (Sec. II-B)
