"""The scenario's modelling options (docs/model.md, "Modelling variants"): batched equal to the loop
reference under every option, beliefs and tables distributions, and the options' own formulas."""

from __future__ import annotations

import numpy as np
import pytest
from core_strategies import scenarios
from hypothesis import given, settings
from hypothesis import strategies as st
from test_beliefs import inert_of, random_inputs

from core.model import beliefs
from core.model import env as E
from core.model.reference import (
    Message,
    ReferenceEnv,
    reference_belief_reward,
    reference_belief_update,
    reference_system_reward,
)
from core.model.rewards import belief_reward, belief_reward_lm, system_reward
from core.model.tables import CORRUPTED, INTACT, build_tables
from core.spec.presets import DISASTER_RELIEF, DISASTER_RELIEF_AUX, uniform_team
from core.spec.specs import CommParams, ObservationParams, ScenarioSpec, SpecError, scenario_from_dict, to_dict

OPTIONS = [dict(u_form=f, u_scope=sc, unheard=un) for f in ("additive", "mixture") for sc in ("all", "news")
           for un in ("absent", "last_known")]


@pytest.fixture(autouse=True)
def numpy_path(monkeypatch):
    monkeypatch.setenv("HTLAB_KERNELS", "numpy")  # the numpy code is the one held to the loop reference here


def _assumed(r, B, n, p):
    a = r.integers(-1, p, (B, n, n))
    a[:, np.arange(n), np.arange(n)] = -1
    return a


def _batched(inp, t, inert, opts, assumed):
    rel, cor = t.comm[inp["comm"]][..., INTACT], t.comm[inp["comm"]][..., CORRUPTED]
    extra = dict(opts, assumed=assumed) if opts["unheard"] == "last_known" else opts
    return beliefs.update(inp["belief"], inp["assign"], inp["caps"], inp["sensing"], inp["u"], inp["own_obs"],
                          inp["heard"], inp["heard_obs"], rel, cor, t, inert, **extra)


def _reference(inp, t, inert, opts, assumed, b, i):
    n = inp["assign"].shape[1]
    msgs = [Message(j, int(inp["assign"][b, j]), tuple(int(x) for x in inp["caps"][b, j]), int(inp["sensing"][b, j]),
                    int(inp["comm"][b, j]), tuple(int(x) for x in inp["heard_obs"][b, i, j]))
            for j in range(n) if j != i and inp["heard"][b, i, j]]
    extra = []
    if opts["unheard"] == "last_known":
        extra = [(int(assumed[b, i, j]), tuple(int(x) for x in inp["caps"][b, j])) for j in range(n)
                 if j != i and not inp["heard"][b, i, j] and assumed[b, i, j] >= 0]
    return reference_belief_update(inp["belief"][b, i], int(inp["assign"][b, i]), inp["caps"][b, i],
                                   int(inp["sensing"][b, i]), float(inp["u"][b, i]), inp["own_obs"][b, i], msgs, t,
                                   inert, u_form=opts["u_form"], u_scope=opts["u_scope"], assumed=extra)


@settings(max_examples=40, deadline=None)
@given(s=scenarios(max_houses=4, max_levels=5), n=st.integers(1, 4), seed=st.integers(0, 2**32 - 1),
       sharp=st.booleans(), k=st.integers(0, len(OPTIONS) - 1), floor=st.sampled_from([0.0, 1e-3, 0.2]))
def test_batched_update_equals_reference_under_every_option(s, n, seed, sharp, k, floor):
    r = np.random.default_rng(seed)
    s = scenario_from_dict({**to_dict(s), "observation": {**to_dict(s.observation), "floor": floor}})
    inp, t = random_inputs(r, s, 2, n, sharp)
    inert, opts, assumed = inert_of(s), OPTIONS[k], _assumed(r, 2, n, s.houses)
    out = _batched(inp, t, inert, opts, assumed)
    assert np.isfinite(out).all() and (out >= 0).all()
    np.testing.assert_allclose(out.sum(-1), 1.0, atol=1e-9)
    for b in range(2):
        for i in range(n):
            np.testing.assert_allclose(out[b, i], _reference(inp, t, inert, opts, assumed, b, i), rtol=0, atol=1e-10)


@pytest.mark.parametrize("opts", OPTIONS)
def test_batched_equals_reference_on_presets(opts):
    r = np.random.default_rng(7)
    for s in (DISASTER_RELIEF, DISASTER_RELIEF_AUX):
        inp, t = random_inputs(r, s, 5, 4)
        inert, assumed = inert_of(s), _assumed(r, 5, 4, s.houses)
        out = _batched(inp, t, inert, opts, assumed)
        for b in range(5):
            for i in range(4):
                np.testing.assert_allclose(out[b, i], _reference(inp, t, inert, opts, assumed, b, i), atol=1e-10)


def test_default_options_are_the_original_update_bit_for_bit():
    r = np.random.default_rng(3)
    inp, t = random_inputs(r, DISASTER_RELIEF_AUX, 4, 4, sharp=True)
    inert = inert_of(DISASTER_RELIEF_AUX)
    plain = beliefs.update(
        inp["belief"], inp["assign"], inp["caps"], inp["sensing"], inp["u"], inp["own_obs"], inp["heard"],
        inp["heard_obs"], t.comm[inp["comm"]][..., INTACT], t.comm[inp["comm"]][..., CORRUPTED], t, inert)
    named = _batched(inp, t, inert, OPTIONS[0], None)
    assert np.array_equal(plain, named)


def test_mixture_is_the_additive_form_at_the_mapped_u():
    """(b + u_a) / (1 + L u_a) = e^-u b + (1 - e^-u) / L exactly when u = ln(1 + L u_a)."""
    r = np.random.default_rng(0)
    inp, t = random_inputs(r, DISASTER_RELIEF, 3, 3)
    inert = inert_of(DISASTER_RELIEF)
    inp["u"] = r.choice([0.0, 0.01, 0.1, 1.0], (3, 3))
    add = _batched(inp, t, inert, OPTIONS[0], None)
    inp["u"] = np.log1p(DISASTER_RELIEF.levels * inp["u"])
    mix = _batched(inp, t, inert, dict(OPTIONS[0], u_form="mixture"), None)
    np.testing.assert_allclose(mix, add, rtol=0, atol=1e-12)


def test_mixture_spans_past_only_to_newest_only():
    """u = 0: the prediction kept; u large: the prior is uniform, so the belief is the normalised likelihood."""
    r = np.random.default_rng(1)
    inp, t = random_inputs(r, DISASTER_RELIEF, 2, 3)
    inert = inert_of(DISASTER_RELIEF)
    inp["u"] = np.zeros((2, 3))
    zero = _batched(inp, t, inert, dict(OPTIONS[0], u_form="mixture"), None)
    np.testing.assert_array_equal(zero, _batched(inp, t, inert, OPTIONS[0], None))
    inp["u"] = np.full((2, 3), 100.0)
    inp["heard"][:] = False
    top = _batched(inp, t, inert, dict(OPTIONS[0], u_form="mixture"), None)
    own = t.obs[0, inp["sensing"][0, 0], :, inp["own_obs"][0, 0, 0]]
    np.testing.assert_allclose(top[0, 0, inp["assign"][0, 0], 0], own / own.sum(), atol=1e-12)
    others = [h for h in range(3) if h != inp["assign"][0, 0]]
    np.testing.assert_allclose(top[0, 0, others], 1.0 / 5, atol=1e-12)  # no news: uniform


def test_news_scope_leaves_houses_without_news_at_the_prediction():
    r = np.random.default_rng(2)
    inp, t = random_inputs(r, DISASTER_RELIEF, 2, 3)
    inp["heard"][:] = False
    inp["u"] = np.full((2, 3), 0.5)
    inert = inert_of(DISASTER_RELIEF)
    out = _batched(inp, t, inert, dict(OPTIONS[0], u_scope="news"), None)
    pred = beliefs.predict(inp["belief"], np.where(np.arange(3)[None, None, :, None] == inp["assign"][..., None, None],
                                                   inp["caps"][:, :, None, :], 0), t, inert)
    for b in range(2):
        for i in range(3):
            for h in range(3):
                if h != inp["assign"][b, i]:
                    np.testing.assert_allclose(out[b, i, h], pred[b, i, h], atol=1e-12)


def test_last_known_counts_an_unheard_agent_at_its_last_house():
    s = ScenarioSpec().validate()
    t = build_tables(s, 2)
    b = np.zeros((1, 2, 3, 2, 5))
    b[..., 4] = 1.0  # every house at the top level
    args = (b, np.array([[0, 2]]), np.array([[[0, 0], [5, 5]]]), np.array([[2, 2]]), np.zeros((1, 2)),
            np.zeros((1, 2, 2), dtype=np.int64), np.zeros((1, 2, 2), dtype=bool), np.zeros((1, 2, 2, 2), np.int64),
            np.zeros((1, 2)), np.zeros((1, 2)), t, np.zeros(3, dtype=bool))
    absent = beliefs.update(*args)
    known = beliefs.update(*args, unheard="last_known", assumed=np.array([[[-1, 1], [-1, -1]]]))
    assert absent[0, 0, 1, 0, 3] == 0.0  # nobody known at house 1: the fire cannot drop
    assert known[0, 0, 1, 0, 3] == pytest.approx(t.fire[5, 1, 4, 3])  # agent 1 assumed there with fire 5
    np.testing.assert_array_equal(known[0, 0, [0, 2]], absent[0, 0, [0, 2]])


@pytest.mark.parametrize("opts", [dict(unheard="last_known"), dict(unheard="last_known", u_form="mixture",
                                                                      u_scope="news", credit="per_level")])
def test_env_steps_equal_the_reference_update_with_last_headers(opts):
    """The batched env, step after step, against reference_belief_update fed the same observations and
    messages and the last headers as the reference env keeps them (messages intact or lost: known contents)."""
    s = ScenarioSpec(comm=CommParams(corrupt_share=0.0), **opts).validate()
    team = uniform_team(3, u=0.1)
    params = E.make_params(s, team, 4)
    state = E.reset(np.arange(4, dtype=np.uint64) + 11, params)
    t = params.tables
    last = np.full((4, 3, 3), -1)
    r = np.random.default_rng(5)
    for _ in range(8):
        actions = r.integers(0, 3, (4, 3))
        old = state.belief
        state, info = E.step(state, actions, params)
        for b in range(4):
            for i in range(3):
                msgs = [Message(j, int(actions[b, j]), (2, 2), 2, 2, tuple(int(x) for x in info.obs[b, j]))
                        for j in range(3) if j != i and info.heard[b, i, j]]
                assumed = [(int(last[b, i, j]), (2, 2)) for j in range(3)
                           if j != i and not info.heard[b, i, j] and last[b, i, j] >= 0]
                ref = reference_belief_update(old[b, i], int(actions[b, i]), (2, 2), 2, 0.1, info.obs[b, i], msgs, t,
                                              [False] * 3, u_form=s.u_form, u_scope=s.u_scope, assumed=assumed)
                np.testing.assert_allclose(state.belief[b, i], ref, atol=1e-10)
                assert info.belief_reward[b, i] == pytest.approx(reference_belief_reward(ref, 0.9, 0.4, s.credit))
        last = np.where(info.heard, actions[:, None, :], last)
        np.testing.assert_array_equal(state.last_house, last)


def test_reference_env_runs_every_option():
    s = ScenarioSpec(unheard="last_known", u_form="mixture", u_scope="news", credit="per_level").validate()
    ref = ReferenceEnv(s, uniform_team(3, u=1.0))
    ref.reset(0)
    for _ in range(5):
        out = ref.step([0, 1, 2])
        np.testing.assert_allclose(out.beliefs.sum(-1), 1.0, atol=1e-12)
    assert any(ref.last_house[0][j] >= 0 for j in (1, 2))


# ---------------------------------------------------------------- credit per severity level

def test_per_level_credit_on_known_beliefs():
    b = np.zeros((1, 1, 2, 1, 5))
    b[0, 0, 0, 0, 0] = 1.0  # done: credit 1
    b[0, 0, 1, 0, [1, 3]] = [0.5, 0.5]  # 0.9-quantile level 3: credit 1 - 3/4
    th, w = np.array([[0.9]]), np.array([[0.4]])
    assert belief_reward(b, th, w, "per_level")[0, 0] == pytest.approx(0.4 * (1 + 0.25) / 2)
    assert belief_reward(b, th, w)[0, 0] == pytest.approx(0.4 * 0.5)  # linear: one task of two done
    assert belief_reward(b, np.array([[0.5]]), w, "per_level")[0, 0] == pytest.approx(0.4 * (1 + 0.75) / 2)
    b[0, 0, 1] = 0.0
    b[0, 0, 1, 0, 0] = 1.0
    assert belief_reward(b, th, w, "per_level")[0, 0] == 1.0  # all done: the full reward, as linear


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), b_th=st.floats(1e-3, 1.0), w=st.floats(0.0, 1.0),
       credit=st.sampled_from(["linear", "per_level"]))
def test_rewards_equal_reference_under_both_credits(seed, b_th, w, credit):
    r = np.random.default_rng(seed)
    belief = r.dirichlet(np.full(5, 0.3), size=(3, 4, 3, 2))
    belief[r.random((3, 4, 3, 2)) < 0.3] = np.eye(5)[0]
    bt, ww = np.full((3, 4), b_th), np.full((3, 4), w)
    batched = belief_reward(belief, bt, ww, credit)
    lm = belief_reward_lm(beliefs.to_lm(belief), bt.reshape(-1), ww.reshape(-1), credit).reshape(3, 4)
    for b in range(3):
        for i in range(4):
            ref = reference_belief_reward(belief[b, i], b_th, w, credit)
            assert batched[b, i] == pytest.approx(ref, abs=1e-12)
            assert lm[b, i] == pytest.approx(ref, abs=1e-12)
    s = ScenarioSpec(credit=credit).validate()
    levels = r.integers(0, 5, (6, 3, 2))
    levels[0] = 0
    sysr = system_reward(levels, s)
    assert sysr[0] == 1.0
    for b in range(6):
        assert sysr[b] == pytest.approx(reference_system_reward(levels[b], s), abs=1e-12)


def test_per_level_system_reward_on_known_levels():
    s = ScenarioSpec(credit="per_level").validate()
    levels = np.array([[[0, 0], [0, 4], [2, 0]]])
    assert system_reward(levels, s)[0] == pytest.approx(0.4 * (4 + 0 + 0.5) / 6)


# ---------------------------------------------------------------- observation floor

@settings(max_examples=40, deadline=None)
@given(s=scenarios(), eps=st.floats(1e-6, 0.5))
def test_observation_floor_keeps_distributions_with_every_level_possible(s, eps):
    sf = scenario_from_dict({**to_dict(s), "observation": {**to_dict(s.observation), "floor": eps}})
    o = build_tables(sf, 2).obs  # build_tables checks every table is a distribution
    np.testing.assert_allclose(o.sum(-1), 1.0, atol=1e-12)
    assert (o >= eps / (1 + o.shape[-1] * eps) - 1e-15).all()  # every outcome keeps a share of at least that


def test_observation_floor_zero_is_the_table_bit_for_bit_and_small_floor_values():
    base = build_tables(DISASTER_RELIEF, 3).obs
    assert np.array_equal(build_tables(ScenarioSpec(observation=ObservationParams(floor=0.0)).validate(), 3).obs, base)
    o = build_tables(ScenarioSpec(observation=ObservationParams(floor=0.01)).validate(), 3).obs
    row = np.maximum(base[0, 2, 0], 0.01)
    np.testing.assert_allclose(o[0, 2, 0], row / row.sum(), atol=1e-15)
    assert o[0, 2, 0, 4] == pytest.approx(0.01 / row.sum())


# ---------------------------------------------------------------- validation

@pytest.mark.parametrize(("data", "field", "allowed"), [
    ({"u_form": "log"}, "scenario.u_form", "additive, mixture"),
    ({"u_scope": "some"}, "scenario.u_scope", "all, news"),
    ({"unheard": 1}, "scenario.unheard", "absent, last_known"),
    ({"credit": "quadratic"}, "scenario.credit", "linear, per_level"),
    ({"observation": {"floor": 0.6}}, "scenario.observation.floor", "[0.0, 0.5]"),
    ({"observation": {"floor": -1e-3}}, "scenario.observation.floor", "[0.0, 0.5]"),
])
def test_bad_option_names_field_and_allowed_values(data, field, allowed):
    with pytest.raises(SpecError) as e:
        scenario_from_dict(data)
    assert e.value.field == field and allowed in str(e.value)
    assert "\n" not in str(e.value)


def test_option_defaults_are_the_original_model():
    s = ScenarioSpec()
    assert (s.u_form, s.u_scope, s.unheard, s.credit, s.observation.floor) == ("additive", "all", "absent",
                                                                               "linear", 0.0)
