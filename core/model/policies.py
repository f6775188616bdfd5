"""Decision rules over Q-values or beliefs, batched over [B, n, p].

All draws come from core.model.rng uniforms passed in, so a policy is a pure
function of (values, uniforms) and stays identical when teams are stacked.
"""

from __future__ import annotations

import numpy as np

from core.model.tables import FIRE


def noisy_rational_probs(q: np.ndarray, theta: np.ndarray) -> np.ndarray:
    """Eq. 7: Pr(a|b) ∝ exp(theta Q(b, a)); stable for any theta >= 0 (max subtracted).

    q [..., p], theta [...] (NaN = rational: all mass on the argmax, ties to the first)."""
    theta = np.asarray(theta, dtype=float)
    rational = np.isnan(theta)
    th = np.where(rational, 0.0, theta)[..., None]
    z = th * (q - q.max(-1, keepdims=True))
    e = np.exp(z)
    probs = e / e.sum(-1, keepdims=True)
    if rational.any():
        greedy = np.zeros_like(q)
        np.put_along_axis(greedy, q.argmax(-1)[..., None], 1.0, axis=-1)
        probs = np.where(rational[..., None], greedy, probs)
    return probs


def decide(q: np.ndarray, theta: np.ndarray, u: np.ndarray) -> np.ndarray:
    """Rational agents take argmax Q; noisy-rational ones sample Eq. 7 with uniforms u."""
    theta = np.asarray(theta, dtype=float)
    greedy = q.argmax(-1)
    if np.isnan(theta).all():
        return greedy
    probs = noisy_rational_probs(q, theta)
    cdf = np.cumsum(probs, axis=-1)
    sampled = np.minimum((u[..., None] >= cdf[..., :-1]).sum(-1), q.shape[-1] - 1)
    return np.where(np.isnan(theta), greedy, sampled)


def epsilon_greedy(choice: np.ndarray, epsilon: float | np.ndarray, u_explore: np.ndarray,
                   u_action: np.ndarray, houses: int) -> np.ndarray:
    """With probability epsilon a uniformly random house, else `choice`."""
    random_a = np.minimum((u_action * houses).astype(np.int64), houses - 1)
    return np.where(u_explore < epsilon, random_a, choice)


# Baselines a user compares a learned team against.

def random_policy(u: np.ndarray, houses: int) -> np.ndarray:
    return np.minimum((u * houses).astype(np.int64), houses - 1)


def stay_policy(batch: int, n: int, houses: int) -> np.ndarray:
    """Agent i stays at house i mod p for the whole episode."""
    return np.broadcast_to(np.arange(n) % houses, (batch, n)).copy()


def worst_believed_policy(belief: np.ndarray) -> np.ndarray:
    """Each agent goes to the house with the largest expected demand under its own
    belief (fire weighted first on ties, then lowest index)."""
    L = belief.shape[-1]
    expected = (belief * np.arange(L)).sum(-1)  # [B, n, p, D]
    score = expected.sum(-1) + 1e-6 * expected[..., FIRE]
    return score.argmax(-1)


BASELINES = ("random", "stay", "worst")
