"""Statistics of a potential's policy: how often two or more agents share a house."""

from __future__ import annotations

import numpy as np

from core.model import env
from core.potential.exact import Solution


class Sharing:
    """How often two or more agents share a house, over decisions (levels [N, p, D], actions [N, n]),
    and by the house's worst demand level l: P(>= 2 agents at a house | its worst level is l)."""

    def __init__(self, houses: int, levels: int):
        self.houses = houses
        self.shared, self.mass = 0.0, 0.0
        self.by_num, self.by_den = np.zeros(levels), np.zeros(levels)

    def add(self, levels: np.ndarray, actions: np.ndarray, weights: np.ndarray | None = None) -> None:
        N = len(actions)
        w = np.ones(N) if weights is None else np.asarray(weights, float)
        count = np.zeros((N, self.houses), dtype=np.int64)
        np.add.at(count, (np.arange(N)[:, None], actions), 1)
        crowded = count >= 2
        worst = np.asarray(levels).max(-1)  # [N, p]
        # both sums by np.sum over arrays of one shape, so the same summation order: the crowded mass is then
        # never above the whole (fl(+) is monotone), and shared stays a probability (a BLAS dot of w with the
        # mask summed in another order and gave 1.0000000000000107 on an AMD EPYC)
        self.shared += float((w * crowded.any(1)).sum())
        self.mass += float(w.sum())
        for lv in range(len(self.by_num)):
            at = worst == lv
            self.by_den[lv] += float((w[:, None] * at).sum())
            self.by_num[lv] += float((w[:, None] * (at & crowded)).sum())

    def result(self) -> dict:
        by = [float(n / d) if d > 0 else None for n, d in zip(self.by_num, self.by_den, strict=True)]
        return {"shared": self.shared / self.mass if self.mass > 0 else None, "by_level": by}


class CountingPolicy:
    """Any Policy, with `Sharing` of its first decisions and of all its decisions."""

    def __init__(self, policy, houses: int, levels: int):
        self.policy = policy
        self.first, self.all = Sharing(houses, levels), Sharing(houses, levels)

    def __call__(self, state: env.EnvState, t: int) -> np.ndarray:
        actions = self.policy(state, t)
        self.all.add(state.levels, actions)
        if t == 0:
            self.first.add(state.levels, actions)
        return actions


def first_decision(solution: Solution, heavy: bool | None = None) -> dict:
    """`Sharing` of the first decision, exact: every state weighted by b⁰."""
    pb = solution.problem
    b0 = pb.initial(heavy)
    s = np.flatnonzero(b0)
    levels = np.zeros((len(s), pb.scenario.houses, pb.dims[1]), dtype=np.int64)
    levels[:, : pb.dims[0]] = pb.level_table[s]
    out = Sharing(pb.scenario.houses, pb.dims[2])
    out.add(levels, pb.joint[solution.policy[0, s].astype(np.int64)], b0[s])
    return out.result()
