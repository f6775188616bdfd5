"""The loop reference: MADP's joint model exactly; its episodes follow the batched env's distributions."""

from __future__ import annotations

import itertools
from dataclasses import replace

import numpy as np
import pytest
from core_strategies import assert_frequencies, madp_house, scenarios
from hypothesis import given, settings
from hypothesis import strategies as st

from core.model import env as E
from core.model import rng
from core.model.reference import (
    ReferenceEnv,
    reference_belief_reward,
    reference_initial_belief,
    reference_message_probs,
    reference_observation_probs,
    reference_system_reward,
    reference_transition_probs,
)
from core.model.tables import FIRE, build_tables
from core.spec.presets import DISASTER_RELIEF, DISASTER_RELIEF_AUX, FIREFIGHTING_CLASSIC, fig4_team, uniform_team
from core.spec.specs import AgentSpec, TeamSpec

FF_TEAM = uniform_team(2, fire=1, rescue=0)


def madp_joint(s1, ja, s2) -> float:
    """ProblemFireFighting::ComputeTransitionProb: product over houses."""
    p = 1.0
    for h in range(len(s1)):
        nb = (h > 0 and s1[h - 1] > 0) or (h + 1 < len(s1) and s1[h + 1] > 0)
        p *= madp_house(s1[h], sum(a == h for a in ja), nb)[s2[h]]
    return p


def test_firefighting_joint_transitions_are_madp():
    t = build_tables(FIREFIGHTING_CLASSIC, 2)
    caps = [(1,), (1,)]
    for s1 in itertools.product(range(3), repeat=3):
        for ja in itertools.product(range(3), repeat=2):
            probs = reference_transition_probs(np.array(s1)[:, None], ja, caps, t, FIREFIGHTING_CLASSIC)
            total = 0.0
            for s2 in itertools.product(range(3), repeat=3):
                ours = float(np.prod([probs[h, FIRE, s2[h]] for h in range(3)]))
                assert ours == pytest.approx(madp_joint(s1, ja, s2), abs=1e-12), (s1, ja, s2)
                total += ours
            assert total == pytest.approx(1.0)


def test_firefighting_batched_episode_frequencies_are_madp():
    """Whole-state transitions of the batched env over many samples against MADP's joint table."""
    B = 6000
    params = E.make_params(FIREFIGHTING_CLASSIC, FF_TEAM, B)
    state = E.reset(rng.seed_keys(8, B), params)
    actions = np.random.default_rng(8).integers(0, 3, (B, 2))
    new, _ = E.step(state, actions, params)
    s1_all, s2_all = state.levels[..., 0], new.levels[..., 0]
    counts, expected = np.zeros(27), np.zeros(27)
    var = np.zeros(27)
    rows: dict[tuple, np.ndarray] = {}
    for b in range(B):
        s1, ja = tuple(s1_all[b]), tuple(actions[b])
        if (s1, ja) not in rows:
            rows[s1, ja] = np.array([madp_joint(s1, ja, s2) for s2 in itertools.product(range(3), repeat=3)])
        p = rows[s1, ja]
        counts[np.ravel_multi_index(tuple(s2_all[b]), (3, 3, 3))] += 1
        expected += p
        var += p * (1 - p)
    assert_frequencies(counts, expected, var, what="FireFighting joint next states")
    # The observation model is MADP's too (Flames 0.2 / 0.5 / 0.8), checked in test_env.


@settings(max_examples=40, deadline=None)
@given(s=scenarios(), n=st.integers(1, 4), seed=st.integers(0, 2**32 - 1))
def test_reference_transition_rows_are_distributions(s, n, seed):
    r = np.random.default_rng(seed)
    t = build_tables(s, n)
    levels = r.integers(0, s.levels, (s.houses, s.demands))
    actions = r.integers(0, s.houses, n)
    caps = r.integers(0, 6, (n, s.demands))
    probs = reference_transition_probs(levels, actions, caps, t, s, aux_active=bool(r.integers(2)))
    assert probs.shape == (s.houses, s.demands, s.levels)
    assert (probs >= 0).all()
    np.testing.assert_allclose(probs.sum(-1), 1.0, atol=1e-12)
    for sensing in range(6):
        np.testing.assert_allclose(reference_observation_probs(levels[0], sensing, t).sum(-1), 1.0)
    for c in range(6):
        assert sum(reference_message_probs(c, t).values()) == pytest.approx(1.0)


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), b_th=st.floats(1e-6, 1.0), w=st.floats(0.0, 1.0))
def test_reference_rewards_equal_batched(seed, b_th, w):
    r = np.random.default_rng(seed)
    s = replace(DISASTER_RELIEF, system_w=float(r.choice([0.0, 0.4]))).validate()
    belief = r.dirichlet(np.full(5, 0.2), size=(4, 3, 2))
    levels = r.integers(0, 2, (4, 3, 2))
    batched = E.belief_reward(belief[None], np.full((1, 4), b_th), np.full((1, 4), w))[0]
    for i in range(4):
        assert reference_belief_reward(belief[i], b_th, w) == pytest.approx(batched[i], abs=1e-12)
    sys_b = E.system_reward(levels, s)
    for b in range(4):
        assert reference_system_reward(levels[b], s) == pytest.approx(sys_b[b], abs=1e-12)
        assert reference_system_reward(levels[b, :, :1], FIREFIGHTING_CLASSIC) == -levels[b, :, 0].sum()


def test_reference_initial_belief_equals_batched():
    for s in (DISASTER_RELIEF, DISASTER_RELIEF_AUX, FIREFIGHTING_CLASSIC):
        params = E.make_params(s, uniform_team(2), 1)
        np.testing.assert_array_equal(reference_initial_belief(s, params.tables), E.initial_belief(params)[0, 0])


def run_reference(env: ReferenceEnv, seed: int, actions):
    env.reset(seed)
    return [env.step(a) for a in actions]


def test_reference_same_seed_same_trajectory():
    env = ReferenceEnv(DISASTER_RELIEF, fig4_team(1))
    actions = np.random.default_rng(0).integers(0, 3, (6, 3))
    a, b = run_reference(env, 5, actions), run_reference(env, 5, actions)
    for x, y in zip(a, b, strict=True):
        np.testing.assert_array_equal(x.levels, y.levels)
        np.testing.assert_array_equal(x.beliefs, y.beliefs)
        np.testing.assert_array_equal(x.heard_obs, y.heard_obs)
    c = run_reference(env, 6, actions)
    assert any(not np.array_equal(x.beliefs, y.beliefs) for x, y in zip(a, c, strict=True))


def test_reference_step_order_and_events():
    team = TeamSpec(tuple(AgentSpec(sensing=5, comm=5) for _ in range(3))).validate()
    s = replace(DISASTER_RELIEF_AUX, sudden_event=2).validate()
    env = ReferenceEnv(s, team, evaluation=True)
    env.reset(1)
    assert (env.levels[6:] == 4).all()
    assert (env.beliefs[:, 6:, :, 0] == 1).all()
    for t in range(1, 5):
        st_ = env.step([0, 6, 7])
        # Observations are of the state after the transition (and the event): within one level.
        for i, h in enumerate([0, 6, 7]):
            assert (np.abs(st_.obs[i] - st_.levels[h]) <= 1).all()
        if t == 2:
            assert (st_.levels[:, FIRE] == 4).all()
        np.testing.assert_allclose(st_.beliefs.sum(-1), 1.0)
    train = ReferenceEnv(s, team)
    train.reset(1)
    for _ in range(4):
        assert (train.step([6, 6, 7]).levels[6:] == 0).all()


def test_reference_env_transition_frequencies():
    env = ReferenceEnv(FIREFIGHTING_CLASSIC, FF_TEAM)
    r = np.random.default_rng(2)
    counts, expected, var = np.zeros((3, 3, 3)), np.zeros((3, 3, 3)), np.zeros((3, 3, 3))
    for ep in range(250):
        env.reset(ep)
        for _ in range(4):
            before, a = env.levels.copy(), r.integers(0, 3, 2)
            probs = reference_transition_probs(before, a, env.caps, env.tables, env.scenario)
            after = env.step(a).levels
            for h in range(3):
                counts[h, before[h, 0], after[h, 0]] += 1
                expected[h, before[h, 0]] += probs[h, 0]
                var[h, before[h, 0]] += probs[h, 0] * (1 - probs[h, 0])
    assert_frequencies(counts, expected, var, what="reference env transitions")


def two_sample_close(x: np.ndarray, y: np.ndarray, what: str, sigmas: float = 5.0) -> None:
    """Means of two samples agree within `sigmas` standard errors."""
    se = np.sqrt(x.var(0) / len(x) + y.var(0) / len(y)) + 1e-12
    diff = np.abs(x.mean(0) - y.mean(0))
    assert (diff <= sigmas * se).all(), f"{what}: {x.mean(0)} vs {y.mean(0)} (se {se})"


def test_reference_and_batched_env_agree_in_distribution():
    """Same model, different random numbers: whole-episode statistics agree."""
    s = DISASTER_RELIEF
    team = TeamSpec((AgentSpec(fire=1, rescue=1, sensing=1, comm=0, u=0.1), AgentSpec(fire=3, rescue=2, comm=4),
                     AgentSpec(fire=2, rescue=3, sensing=5, comm=2))).validate()
    T, actions = 4, np.array([[0, 1, 1], [0, 1, 2], [2, 2, 2], [1, 0, 2]])
    B = 3000
    params = E.make_params(s, team, B)
    state = E.reset(rng.seed_keys(77, B), params)
    b_rew = []
    for t in range(T):
        state, info = E.step(state, np.broadcast_to(actions[t], (B, 3)), params)
        b_rew.append(info.belief_reward)
    batched = np.concatenate([
        np.eye(5)[state.levels].reshape(B, -1),  # level frequencies per house and demand
        state.belief[:, :, :, :, 0].reshape(B, -1),  # each agent's P(level 0) of every task
        np.stack(b_rew, -1).reshape(B, -1),
    ], axis=1)
    env = ReferenceEnv(s, team)
    rows = []
    for ep in range(300):
        env.reset(1000 + ep)
        rr = [env.step(actions[t]).belief_rewards for t in range(T)]
        rows.append(np.concatenate([np.eye(5)[env.levels].ravel(), env.beliefs[:, :, :, 0].ravel(),
                                    np.stack(rr, -1).ravel()]))
    two_sample_close(batched, np.array(rows), "batched vs reference episode statistics")
