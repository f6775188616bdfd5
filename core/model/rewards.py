"""Rewards: the belief reward of Eq. 6 and the system reward "computed the same way".

Eq. 6, f_R(b) = W_l^T R_l: the mission counts as complete for an agent when it is at least b_th
sure every task (house and demand) is at level 0, and then pays 1; below that it pays partial
credit w times the share of credit earned over the P = p x D tasks. The scenario's `credit`
says what one task earns (docs/model.md, "Rewards"):

- "linear" (the original): 1 if the task is done (P(level 0) >= b_th), else 0.
- "per_level": 1 - l / (L - 1), l the task's b_th-quantile level (the lowest level l with
  P(level <= l) >= b_th): credit for every severity level removed, R_l of Eq. 6 read as the
  reward at each task severity level l. A done task (l = 0) earns 1, one at the top level 0.

The system reward applies the same rule to the true levels (a task's level is known; b_th is moot).
"""

from __future__ import annotations

import numpy as np

from core.model.tables import FIRE
from core.spec.specs import ScenarioSpec


def quantile_level(cdf: np.ndarray, b_th: np.ndarray, axis: int) -> np.ndarray:
    """The lowest level l with cdf[l] >= b_th along `axis` (cdf a cumulative sum over the levels);
    the top level when rounding keeps every cdf value below b_th."""
    L = cdf.shape[axis]
    return np.minimum((cdf < b_th).sum(axis), L - 1)


def belief_reward(belief: np.ndarray, b_th: np.ndarray, w: np.ndarray, credit: str = "linear") -> np.ndarray:
    """[B, n]: Eq. 6 on beliefs [B, n, p, D, L] with each agent's b_th, w [B, n]."""
    if credit == "per_level":
        L = belief.shape[-1]
        q = quantile_level(np.cumsum(belief, axis=-1), b_th[..., None, None, None], axis=-1)  # [B, n, p, D]
        earned = (1.0 - q / (L - 1)).reshape(q.shape[:2] + (-1,)).mean(-1)
        return np.where((q == 0).reshape(q.shape[:2] + (-1,)).all(-1), 1.0, w * earned)
    done = belief[..., 0] >= b_th[..., None, None]  # [B, n, p, D]
    frac = done.reshape(done.shape[:2] + (-1,)).mean(-1)
    return np.where(frac >= 1.0, 1.0, w * frac)


def belief_reward_lm(post: np.ndarray, b_th: np.ndarray, w: np.ndarray, credit: str = "linear") -> np.ndarray:
    """[R]: the same on a level-major belief [D, L, p, R] (b_th, w [R]), as core.model.env.step computes it."""
    D, L, p, _ = post.shape
    if credit == "per_level":
        q = quantile_level(np.cumsum(post, axis=1), b_th, axis=1)  # [D, p, R]
        earned = (1.0 - q / (L - 1)).sum((0, 1)) / (p * D)
        return np.where((q == 0).all((0, 1)), 1.0, w * earned)
    done = (post[:, 0] >= b_th).sum((0, 1)) / (p * D)
    return np.where(done >= 1.0, 1.0, w * done)


def system_reward(levels: np.ndarray, scenario: ScenarioSpec) -> np.ndarray:
    """[B]: the same reward on the true state [B, p, D] with system_w, or MADP's -sum of fire levels."""
    if scenario.system_reward == "negative_fire":
        return -levels[..., FIRE].sum(-1).astype(float)
    flat = levels.reshape(levels.shape[0], -1)
    if scenario.credit == "per_level":
        earned = (1.0 - flat / (scenario.levels - 1)).mean(-1)
        return np.where((flat == 0).all(-1), 1.0, scenario.system_w * earned)
    frac = (flat == 0).mean(-1)
    return np.where(frac >= 1.0, 1.0, scenario.system_w * frac)
