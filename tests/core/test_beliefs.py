"""Beliefs (Eq. 2): always distributions, and the batched update equals the loop reference, on either path
of beliefs.update (`path`): the compiled kernel (the default) and the numpy code (HTLAB_KERNELS=numpy).
tests/core/test_kernels.py holds the two paths to each other."""

from __future__ import annotations

import contextlib
import os

import numpy as np
import pytest
from core_strategies import scenarios
from hypothesis import given, settings
from hypothesis import strategies as st

from core.model import beliefs, kernels
from core.model.reference import Message, reference_belief_update
from core.model.tables import CORRUPTED, FIRE, INTACT, RESCUE, build_tables
from core.spec.presets import DISASTER_RELIEF, DISASTER_RELIEF_AUX, FIREFIGHTING_CLASSIC
from core.spec.specs import CommParams, ObservationParams, ScenarioSpec

PATHS = ["kernel", "numpy"]


@contextlib.contextmanager
def on_path(path: str):
    """beliefs.update (and env.step) on `path`: "kernel" (the default) or "numpy" (HTLAB_KERNELS=numpy)."""
    old = os.environ.get(kernels.ENV)
    if path == "numpy":
        os.environ[kernels.ENV] = "numpy"
    else:
        os.environ.pop(kernels.ENV, None)
    try:
        assert kernels.enabled() == (path == "kernel")
        yield
    finally:
        os.environ.pop(kernels.ENV, None)
        if old is not None:
            os.environ[kernels.ENV] = old


def random_inputs(r: np.random.Generator, s: ScenarioSpec, B: int, n: int, sharp: bool = False):
    """Random valid inputs of beliefs.update: beliefs (some with exact zeros), assignments,
    capabilities, observations, heard masks, u >= 0."""
    p, D, L = s.houses, s.demands, s.levels
    t = build_tables(s, n)
    belief = r.dirichlet(np.full(L, 0.3 if sharp else 1.0), size=(B, n, p, D))
    if sharp:  # exact zeros and deltas, the u = 0 corner of the fallbacks
        belief = np.where(belief < 0.05, 0.0, belief)
        belief[r.random((B, n, p, D)) < 0.2] = np.eye(L)[r.integers(0, L)]
        belief /= belief.sum(-1, keepdims=True)
    comm = r.integers(0, 6, (B, n))
    return dict(
        belief=belief,
        assign=r.integers(0, p, (B, n)),
        caps=r.integers(0, 6, (B, n, D)),
        sensing=r.integers(0, 6, (B, n)),
        u=r.choice([0.0, 0.0, 1e-3, 0.2, 1.0, 50.0], (B, n)),
        own_obs=r.integers(0, t.n_obs, (B, n, D)),
        heard=r.random((B, n, n)) < 0.6,
        heard_obs=r.integers(0, t.n_obs, (B, n, n, D)),
        comm=comm,
    ), t


def batched(inp, t, inert):
    rel, cor = t.comm[inp["comm"]][..., INTACT], t.comm[inp["comm"]][..., CORRUPTED]
    return beliefs.update(inp["belief"], inp["assign"], inp["caps"], inp["sensing"], inp["u"], inp["own_obs"],
                          inp["heard"], inp["heard_obs"], rel, cor, t, inert)


def reference(inp, t, inert, b: int, i: int):
    n = inp["assign"].shape[1]
    msgs = [
        Message(j, int(inp["assign"][b, j]), tuple(int(x) for x in inp["caps"][b, j]), int(inp["sensing"][b, j]),
                int(inp["comm"][b, j]), tuple(int(x) for x in inp["heard_obs"][b, i, j]))
        for j in range(n) if j != i and inp["heard"][b, i, j]
    ]
    return reference_belief_update(inp["belief"][b, i], int(inp["assign"][b, i]), inp["caps"][b, i],
                                   int(inp["sensing"][b, i]), float(inp["u"][b, i]), inp["own_obs"][b, i], msgs, t,
                                   inert)


def inert_of(s: ScenarioSpec) -> np.ndarray:
    inert = np.zeros(s.houses, dtype=bool)
    inert[s.regular:] = True
    return inert


@pytest.mark.parametrize("path", PATHS)
@settings(max_examples=60, deadline=None)
@given(s=scenarios(), n=st.integers(1, 4), seed=st.integers(0, 2**32 - 1), sharp=st.booleans())
def test_beliefs_stay_distributions(path, s, n, seed, sharp):
    r = np.random.default_rng(seed)
    inp, t = random_inputs(r, s, 3, n, sharp)
    with on_path(path):
        out = batched(inp, t, inert_of(s))
    assert out.shape == inp["belief"].shape
    assert np.isfinite(out).all()
    assert (out >= 0).all()
    np.testing.assert_allclose(out.sum(-1), 1.0, atol=1e-9)


@pytest.mark.parametrize("path", PATHS)
@settings(max_examples=40, deadline=None)
@given(s=scenarios(max_houses=4, max_levels=5), n=st.integers(1, 4), seed=st.integers(0, 2**32 - 1),
       sharp=st.booleans())
def test_batched_update_equals_reference(path, s, n, seed, sharp):
    r = np.random.default_rng(seed)
    inp, t = random_inputs(r, s, 2, n, sharp)
    inert = inert_of(s)
    with on_path(path):
        out = batched(inp, t, inert)
    for b in range(2):
        for i in range(n):
            np.testing.assert_allclose(out[b, i], reference(inp, t, inert, b, i), rtol=0, atol=1e-10)


@pytest.mark.parametrize("path", PATHS)
def test_batched_update_equals_reference_on_presets(path):
    r = np.random.default_rng(2024)
    for s in (DISASTER_RELIEF, DISASTER_RELIEF_AUX, FIREFIGHTING_CLASSIC):
        for sharp in (False, True):
            inp, t = random_inputs(r, s, 6, 4, sharp)
            inert = inert_of(s)
            with on_path(path):
                out = batched(inp, t, inert)
            for b in range(6):
                for i in range(4):
                    np.testing.assert_allclose(out[b, i], reference(inp, t, inert, b, i), rtol=0, atol=1e-10)


@pytest.mark.parametrize("path", PATHS)
def test_contradicting_evidence_keeps_the_prediction(path):
    # Intact-only messages (corrupt_share 0) about one house reporting levels 0 and 4:
    # no level explains both; the update must still return a distribution.
    s = ScenarioSpec(houses=1, rescue=False, comm=CommParams(corrupt_share=0.0),
                     observation=ObservationParams(base_accuracy=0.5, accuracy_slope=0.1)).validate()
    t = build_tables(s, 2)
    belief = np.full((1, 2, 1, 1, 5), 0.2)
    with on_path(path):
        out = beliefs.update(belief, np.zeros((1, 2), int), np.ones((1, 2, 1), int), np.full((1, 2), 5),
                             np.zeros((1, 2)), np.array([[[0], [4]]]), np.ones((1, 2, 2), bool),
                             np.array([[[[0], [4]], [[0], [4]]]]), np.full((1, 2), t.comm[5, INTACT]),
                             np.full((1, 2), t.comm[5, CORRUPTED]), t, np.zeros(1, bool))
    np.testing.assert_allclose(out.sum(-1), 1.0)
    bbar = beliefs.predict(belief, np.full((1, 2, 1, 1), 2), t, np.zeros(1, bool))
    np.testing.assert_allclose(out, bbar)


def test_apply_evidence_fallbacks():
    bbar = np.array([[1.0, 0.0, 0.0], [0.2, 0.3, 0.5], [0.5, 0.5, 0.0]])
    lik = np.array([[0.0, 0.5, 0.5], [0.0, 0.0, 0.0], [1.0, 3.0, 0.0]])
    out = beliefs.apply_evidence(bbar, lik)
    np.testing.assert_allclose(out[0], [0, 0.5, 0.5])  # ruled-out prediction: the likelihood wins
    np.testing.assert_allclose(out[1], bbar[1])  # no evidence can hold: keep the prediction
    np.testing.assert_allclose(out[2], [0.25, 0.75, 0])  # ordinary Bayes


def test_uniform_prior():
    """The one formula (every path calls it), against numbers worked by hand."""
    b = np.array([1.0, 0.0, 0.0, 0.0])
    prior = beliefs.uniform_prior
    np.testing.assert_allclose(prior(b, 0.0, 4), b)
    np.testing.assert_allclose(prior(b, 1.0, 4), [2 / 5, 1 / 5, 1 / 5, 1 / 5])  # (b + 1) / (1 + 4)
    np.testing.assert_allclose(prior(b, 1e9, 4), 0.25, atol=1e-8)
    np.testing.assert_allclose(prior(b, 0.0, 4, mixture=True), b)
    np.testing.assert_allclose(prior(b, np.log(2), 4, mixture=True), [5 / 8, 1 / 8, 1 / 8, 1 / 8])  # b / 2 + 1 / 8
    assert prior(0.3, 1.0, 4) == (0.3 + 1.0) / 5.0  # a float in, a float out (the loop reference, the kernels)


def test_neighbour_burning_prob_brute_force():
    r = np.random.default_rng(0)
    p0 = r.random((4, 5))
    out = beliefs.neighbour_burning_prob(p0)
    for row in range(4):
        for h in range(5):
            all_out = np.prod([p0[row, g] for g in (h - 1, h + 1) if 0 <= g < 5])
            assert np.isclose(out[row, h], 1 - all_out)
    assert beliefs.neighbour_burning_prob(np.array([0.3]))[0] == 0.0  # a lone house has no neighbour


@pytest.mark.parametrize("path", PATHS)
def test_unheard_agents_are_counted_absent(path):
    # Agent 0 at house 1 alone; agent 1 also at house 1 but not heard: agent 0 predicts house 1
    # with its own capability only. Heard: with both.
    s = DISASTER_RELIEF
    t = build_tables(s, 2)
    b = np.broadcast_to(t.initial, (1, 2, 3, 2, 5)).copy()
    caps = np.array([[[2, 1], [3, 3]]])
    kwargs = dict(assign=np.array([[1, 1]]), caps=caps, sensing=np.full((1, 2), 2), u=np.zeros((1, 2)),
                  own_obs=np.array([[[2, 2], [2, 2]]]), heard_obs=np.array([[[[2, 2], [2, 2]], [[2, 2], [2, 2]]]]),
                  sender_rel=np.full((1, 2), t.comm[2, INTACT]), sender_corrupt=np.full((1, 2), t.comm[2, CORRUPTED]),
                  tables=t, inert=np.zeros(3, bool))
    with on_path(path):
        deaf = beliefs.update(b, heard=np.zeros((1, 2, 2), bool), **kwargs)
        told = beliefs.update(b, heard=np.ones((1, 2, 2), bool), **kwargs)
    k_own = np.zeros((1, 2, 3, 2), int)
    k_own[0, 0, 1] = caps[0, 0]
    k_both = np.zeros((1, 2, 3, 2), int)
    k_both[0, 0, 1] = caps[0].sum(0)
    for k, out in ((k_own, deaf), (k_both, told)):
        bbar = beliefs.predict(b, k, t, np.zeros(3, bool))
        lik = t.obs[[FIRE, RESCUE], 2, :, 2]
        if out is told:
            lik = lik * (t.comm[2, INTACT] * lik + t.comm[2, CORRUPTED] / 5)
        np.testing.assert_allclose(out[0, 0, 1], beliefs.apply_evidence(bbar[0, 0, 1], lik))
        np.testing.assert_allclose(out[0, 0, 0], bbar[0, 0, 0])  # no news of house 0: the prediction


def test_inert_houses_are_predicted_unchanged():
    s = DISASTER_RELIEF_AUX
    t = build_tables(s, 1)
    b = np.zeros((1, 1, s.houses, 2, 5))
    b[..., 0] = 1.0
    k = np.zeros((1, 1, s.houses, 2), int)
    inert = np.zeros(s.houses, bool)
    inert[-2:] = True
    b[0, 0, 5, FIRE] = [0, 0, 0, 0, 1.0]  # the neighbour of auxiliary house 6 burns
    out = beliefs.predict(b, k, t, inert)
    np.testing.assert_array_equal(out[0, 0, 6:], b[0, 0, 6:])
    assert out[0, 0, 4, FIRE, 1] > 0  # a regular neighbour catches fire


def test_message_likelihood_is_intact_plus_uniform_corruption():
    o = np.array([0.9, 0.1, 0.0])
    np.testing.assert_allclose(beliefs.message_likelihood(o, 0.6, 0.2, 3), 0.6 * o + 0.2 / 3)
