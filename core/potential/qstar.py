"""The exact optimum's Q-values at true states, one agent at a time: for every agent i and house a,

    Q*_t(s, (a, π*_{-i}(s)))

the value of sending agent i to house a at step t while its teammates play their part of the
optimal joint action π*_t(s) (core.potential.exact). At a = π*_i(s) it is V*_t(s). This is what a
decentralised agent would want to know of each of its choices if it could see the state; the
planner (core.potential.planner) takes its expectation under an agent's belief, and a learner may
be guided toward it in training.

Computed per state, not as a table over every state: given s, houses move independently, each by
its fire row (its level, the neighbour bit, the joint fire capability) times its rescue row (its
level, its fire, the joint rescue capability), and each row has at most a few nonzero next levels.
So the next states of one (state, joint action) are the product of a few per-house supports:
m^q of them (m = the largest support of a house, 6 with fire and rescue; 216 states at 3 houses,
1296 at 4), gathered from W_{t+1} = R + γ V_{t+1} (`Solution.values`). Batched over rows, agents
and houses; teams stacked with one solution each. Float64, equal to the full backup to 1e-12
(tests/core/test_qstar.py).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from core.model.tables import FIRE, RESCUE
from core.potential.exact import Solution


@dataclass(frozen=True)
class QStar:
    """K exact solutions of one scenario (teams of one size; their states are the same), stacked."""

    solutions: tuple[Solution, ...]

    @property
    def problem(self):
        return self.solutions[0].problem

    def __post_init__(self):
        dims = {s.problem.dims for s in self.solutions}
        if len(dims) != 1 or any(s.values is None or s.policy is None for s in self.solutions):
            raise ValueError("QStar: solutions of one state space, each with its values and policy")
        object.__setattr__(self, "_W", {})  # W_{t+1} per step, made once

    def targets(self, t: int) -> np.ndarray:
        """[K, S] W_{t+1} = R + γ V_{t+1} (after step t+1's sudden event, if any) of every team."""
        if t not in self._W:
            self._W[t] = np.stack([s.problem.target(s.values[t + 1], t) for s in self.solutions])
        return self._W[t]

    def deviation(self, t: int, levels: np.ndarray, run: np.ndarray) -> np.ndarray:
        """[B, n, p] Q*_t(s, (a, π*_{-i}(s))) at the true levels [B, p, D] of rows whose team is
        solutions[run[b]]; t is the step about to be taken (0 .. h-1)."""
        n = self.problem.params.n
        B = len(levels)
        return self._values(t, levels, run, np.broadcast_to(np.arange(n), (B, n)))

    def agent_deviation(self, t: int, levels: np.ndarray, run: np.ndarray, agent: np.ndarray) -> np.ndarray:
        """[B, p] the same for one agent per row (agent[b]): deviation(...)[b, agent[b]]."""
        return self._values(t, levels, run, np.asarray(agent, dtype=np.int64)[:, None])[:, 0]

    def _values(self, t: int, levels: np.ndarray, run: np.ndarray, who: np.ndarray) -> np.ndarray:
        """[B, I, p] for the agents who[b, :] of each row."""
        pb = self.problem
        q, D, L, M, S = pb.dims
        levels = np.asarray(levels, dtype=np.int64)
        run = np.asarray(run, dtype=np.int64)
        B, p = levels.shape[:2]
        n, I = pb.params.n, who.shape[1]
        state = pb.index(levels)
        pol = np.stack([s.policy[t] for s in self.solutions])  # [K, S]
        best = pb.joint[pol[run, state].astype(np.int64)]  # [B, n] the optimal joint action
        # every deviation: agent who[b, i] to house a, the others as in the optimum -> [B, I, a, n]
        acts = np.broadcast_to(best[:, None, None, :], (B, I, p, n)).copy()
        rows, cols = np.arange(B)[:, None], np.arange(I)[None, :]
        acts[rows, cols, :, who] = np.arange(p)  # acts[b, i, a, who[b, i]] = a
        caps = np.stack([s.problem.params.caps[0] for s in self.solutions])[run]  # [B, n, D]
        onehot = acts[..., None] == np.arange(p)  # [B, i, a, agent, house]
        k = np.einsum("biajh,bjd->biahd", onehot, caps)[:, :, :, :q]  # joint capability per state house
        k = np.minimum(k, pb.params.tables.kmax).astype(np.int64)
        idx, prob = self._support(levels, k)  # [B, i, a, q, m] next level of each house and its chance
        nxt = np.zeros(idx.shape[:3] + (1,), dtype=np.int64)
        pr = np.ones(idx.shape[:3] + (1,))
        for h in range(q):  # next states as the product of the houses' supports, row-major like index()
            nxt = (nxt[..., :, None] * M + idx[:, :, :, h, None, :]).reshape(B, I, p, -1)
            pr = (pr[..., :, None] * prob[:, :, :, h, None, :]).reshape(B, I, p, -1)
        flat = self.targets(t).reshape(-1)[run[:, None, None, None] * S + nxt]
        return (pr * flat).sum(-1)

    def _support(self, levels: np.ndarray, k: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Per row, deviation and state house: the house's nonzero next levels (fire x rescue, as
        one index in 0..M-1) and their probabilities, padded with zero-probability entries."""
        pb = self.problem
        q, D, L, M, _ = pb.dims
        tb = pb.params.tables
        fire = levels[..., FIRE]  # [B, p]
        burning = fire > 0
        nb = np.zeros_like(burning)  # a line neighbour burns now (all p houses: inactive auxiliary ones are 0)
        nb[:, 1:] |= burning[:, :-1]
        nb[:, :-1] |= burning[:, 1:]
        f, nbq = fire[:, None, None, :q], nb[:, None, None, :q].astype(np.int64)
        rows_f = tb.fire[k[..., FIRE], nbq, f]  # [B, i, a, q, L]
        sf, pf = _top(rows_f, _width(tb.fire))
        if D == 1:
            return sf, pf
        r = levels[:, None, None, :q, RESCUE]
        rows_r = tb.rescue[k[..., RESCUE], f, r]  # [B, i, a, q, L]: rescue follows the house's current fire
        sr, pr = _top(rows_r, _width(tb.rescue))
        idx = (sf[..., :, None] * L + sr[..., None, :]).reshape(sf.shape[:-1] + (-1,))
        prob = (pf[..., :, None] * pr[..., None, :]).reshape(idx.shape)
        return idx, prob


def _width(table: np.ndarray) -> int:
    """The most nonzero next levels any row of a transition table has."""
    return int((table > 0).sum(-1).max())


def _top(rows: np.ndarray, m: int) -> tuple[np.ndarray, np.ndarray]:
    """The m most likely next levels of each row (every nonzero one, as m is the table's widest row)."""
    order = np.argsort(-rows, axis=-1, kind="stable")[..., :m]
    return order, np.take_along_axis(rows, order, axis=-1)


def deviation_q(solution: Solution, t: int, levels: np.ndarray) -> np.ndarray:
    """[B, n, p] for one team: QStar((solution,)).deviation at levels [B, p, D]."""
    return QStar((solution,)).deviation(t, levels, np.zeros(len(levels), dtype=np.int64))
