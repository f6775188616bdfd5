"""Decision rules: Eq. 7's noisy-rational softmax, epsilon-greedy, and the baselines."""

from __future__ import annotations

import numpy as np
from core_strategies import assert_frequencies
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from core.model import rng
from core.model.policies import (
    BASELINES,
    decide,
    epsilon_greedy,
    noisy_rational_probs,
    random_policy,
    stay_policy,
    worst_believed_policy,
)


def eq7(q: np.ndarray, theta: float) -> np.ndarray:
    """Eq. 7 as printed, for moderate theta * Q."""
    e = np.exp(theta * q)
    return e / e.sum()


def test_theta_zero_is_uniform():
    q = np.array([[3.0, -1.0, 10.0, 0.5]])
    np.testing.assert_allclose(noisy_rational_probs(q, np.array([0.0])), 0.25)


def test_theta_none_is_argmax_ties_to_first():
    q = np.array([[0.1, 0.7, 0.7, 0.2], [5.0, 1.0, 2.0, 3.0]])
    probs = noisy_rational_probs(q, np.array([np.nan, np.nan]))
    np.testing.assert_array_equal(probs, [[0, 1, 0, 0], [1, 0, 0, 0]])
    np.testing.assert_array_equal(decide(q, np.array([np.nan, np.nan]), np.array([0.99, 0.99])), [1, 0])


def test_huge_theta_is_stable():
    q = np.array([[1.0, 1.0 + 1e-3, -1e6, 1e6 - 1.0], [1e6, -1e6, 0.0, 1e6 - 1e-4]])
    probs = noisy_rational_probs(q, np.array([1e6, 1e6]))
    assert np.isfinite(probs).all()
    np.testing.assert_allclose(probs.sum(-1), 1.0)
    np.testing.assert_allclose(probs[0], [0, 0, 0, 1], atol=1e-300)
    assert probs[1, 0] > probs[1, 3] > 0  # 1e6 * 1e-4 = 100 in the exponent: tiny but not lost to NaN
    # Equal top values share the mass, whatever theta.
    np.testing.assert_allclose(noisy_rational_probs(np.array([[2.0, 2.0, 0.0]]), np.array([1e6])), [[0.5, 0.5, 0]])


@settings(max_examples=100, deadline=None)
@given(q=arrays(np.float64, st.integers(1, 8), elements=st.floats(-1e6, 1e6)),
       theta=st.one_of(st.just(np.nan), st.floats(0.0, 1e6)))
def test_probs_are_distributions_for_any_q_and_theta(q, theta):
    probs = noisy_rational_probs(q[None], np.array([theta]))[0]
    assert np.isfinite(probs).all() and (probs >= 0).all()
    assert abs(probs.sum() - 1.0) < 1e-12
    # A strictly better Q-value is never less likely.
    better = q[:, None] > q[None, :]
    assert (probs[:, None] >= probs[None, :] - 1e-15)[better].all()


def test_moderate_theta_matches_eq7_and_sampled_frequencies():
    q = np.array([0.2, 0.5, 0.1, 0.45, 0.0])
    for theta in (0.5, 2.0, 5.0, 20.0):
        expected = eq7(q, theta)
        np.testing.assert_allclose(noisy_rational_probs(q[None], np.array([theta]))[0], expected, rtol=1e-12)
        N = 20000
        u = rng.uniform(rng.seed_keys(int(theta * 10), 1), 0, (N,))[0]
        a = decide(np.broadcast_to(q, (N, 5)), np.full(N, theta), u)
        assert_frequencies(np.bincount(a, minlength=5), N * expected, what=f"Eq. 7 with theta={theta}")


def test_decide_mixes_rational_and_noisy_agents():
    q = np.array([[[0.0, 1.0, 0.5], [0.0, 1.0, 0.5]]])
    theta = np.array([[np.nan, 0.0]])
    picks = np.array([decide(q, theta, np.array([[x, x]]))[0] for x in np.linspace(0, 0.999, 30)])
    assert (picks[:, 0] == 1).all()  # rational: argmax always
    assert set(picks[:, 1]) == {0, 1, 2}  # theta 0: all houses


def test_epsilon_greedy():
    N = 20000
    u = rng.uniform(rng.seed_keys(3, 1), 0, (N, 2))[0]
    choice = np.full(N, 2)
    np.testing.assert_array_equal(epsilon_greedy(choice, 0.0, u[:, 0], u[:, 1], 4), choice)
    a = epsilon_greedy(choice, 1.0, u[:, 0], u[:, 1], 4)
    assert_frequencies(np.bincount(a, minlength=4), np.full(4, N / 4), what="epsilon 1 is uniform")
    a = epsilon_greedy(choice, 0.2, u[:, 0], u[:, 1], 4)
    expected = np.full(4, 0.2 / 4)
    expected[2] += 0.8
    assert_frequencies(np.bincount(a, minlength=4), N * expected, what="epsilon 0.2")


def test_random_policy_is_uniform_over_houses():
    N = 20000
    u = rng.uniform(rng.seed_keys(4, 1), 0, (N,))[0]
    a = random_policy(u, 5)
    assert a.min() >= 0 and a.max() <= 4
    assert_frequencies(np.bincount(a, minlength=5), np.full(5, N / 5), what="random policy")
    assert random_policy(np.array([1.0 - 2**-53]), 5)[0] == 4


def test_stay_policy():
    a = stay_policy(3, 5, 3)
    np.testing.assert_array_equal(a, [[0, 1, 2, 0, 1]] * 3)


def test_worst_believed_policy():
    L = 5
    b = np.zeros((1, 2, 3, 2, L))
    b[..., 0] = 1.0
    b[0, 0, 1, 0] = np.eye(L)[3]  # agent 0: house 1 fire at 3
    b[0, 0, 2, 1] = np.eye(L)[4]  # agent 0: house 2 rescue at 4 -> worst
    b[0, 1, 0, 0] = np.eye(L)[2]  # agent 1: house 0 fire 2 vs house 2 rescue 2: fire first
    b[0, 1, 2, 1] = np.eye(L)[2]
    np.testing.assert_array_equal(worst_believed_policy(b), [[2, 0]])
    calm = np.zeros((1, 1, 3, 2, L))
    calm[..., 0] = 1.0
    assert worst_believed_policy(calm)[0, 0] == 0  # all believed done: lowest index
    assert BASELINES == ("random", "stay", "worst")
