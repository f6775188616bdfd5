"""Learning curves: discounted returns, trailing mean and std, and the flat table of a run's curve."""

from __future__ import annotations

import numpy as np

from core import stats


def discounted(rewards: np.ndarray, gamma: float) -> np.ndarray:
    """Sum over the last axis of gamma^t r_t."""
    return (rewards * gamma ** np.arange(rewards.shape[-1])).sum(-1)


def curve_table(curve: list[dict], window: int = 20) -> list[dict]:
    """Curve rows with rolling mean/std of the system score and belief reward, flat for CSV."""
    if not curve:
        return []
    sm, ss = stats.rolling([r["system_score"] for r in curve], window)
    bm, bs = stats.rolling([r["belief_reward"] for r in curve], window)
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
