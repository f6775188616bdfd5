"""Learning curves: discounted returns, trailing mean and std, and the flat table of a run's curve."""

from __future__ import annotations

import numpy as np


def discounted(rewards: np.ndarray, gamma: float) -> np.ndarray:
    """Sum over the last axis of gamma^t r_t."""
    return (rewards * gamma ** np.arange(rewards.shape[-1])).sum(-1)


def rolling(values: list[float] | np.ndarray, window: int = 20) -> tuple[np.ndarray, np.ndarray]:
    """Trailing mean and std over the last `window` episodes (fewer at the start)."""
    x = np.asarray(values, dtype=float)
    mean, std = np.empty_like(x), np.empty_like(x)
    c1 = np.concatenate([[0.0], np.cumsum(x)])
    c2 = np.concatenate([[0.0], np.cumsum(x * x)])
    for_idx = np.arange(len(x))
    lo = np.maximum(0, for_idx - window + 1)
    cnt = for_idx - lo + 1
    mean[:] = (c1[for_idx + 1] - c1[lo]) / cnt
    var = (c2[for_idx + 1] - c2[lo]) / cnt - mean**2
    std[:] = np.sqrt(np.maximum(var, 0.0))
    return mean, std


def curve_table(curve: list[dict], window: int = 20) -> list[dict]:
    """Curve rows with rolling mean/std of the system score and belief reward, flat for CSV."""
    if not curve:
        return []
    sm, ss = rolling([r["system_score"] for r in curve], window)
    bm, bs = rolling([r["belief_reward"] for r in curve], window)
    out = []
    for i, r in enumerate(curve):
        row = {"episode": r["episode"], "system_score": r["system_score"], "belief_reward": r["belief_reward"]}
        for a, v in enumerate(r["agent_belief_rewards"]):
            row[f"belief_reward_a{a}"] = v
        row.update({
            "epsilon": r["epsilon"],
            "system_score_mean20": sm[i], "system_score_std20": ss[i],
            "belief_reward_mean20": bm[i], "belief_reward_std20": bs[i],
        })
        out.append(row)
    return out
