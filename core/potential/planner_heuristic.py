"""The planner beyond the exact solver's budget: the look-ahead heuristic planned from each agent's own belief.

Always labelled "heuristic", as the potential's heuristic is: no optimum stands behind it. Where the
exact planner (core.potential.planner) takes the expectation of the optimum's Q under the belief,
here every agent plans the heuristic's look-ahead (core.potential.heuristic: the expected discounted
system reward of the next `window` steps if an assignment were held, houses moving independently)
from its own belief's marginals instead of the true state. For a joint assignment with joint
capabilities k_h per house, house h's (fire, rescue) chain starts from the belief's product of its
marginals, pi_h(m), instead of the true level, and its neighbour bit is "a line neighbour burns" with
the belief's probability 1 - prod_g b_g(fire 0), taken independent of the house's own levels and of
the other houses (mean field). The look-ahead value of the assignment is then

    sum_h E_h[add](k_h) + const + sum_tau prod_h E_h[prod_tau](k_h)

with E_h the expectation under (pi_h, the neighbour bit's probability): the heuristic's own formula
with every per-house table averaged. Agent i values house a as the best such value over the
assignments that send it to a (its teammates assumed to take the rest of that plan); rational agents
take the argmax, which is their part of the best plan under their belief; ties go to that plan's own
house (bonus PREFER, as in the exact planner), then to the lowest. Every leaf (distinct joint
capabilities) is scored when the heuristic would (at most MAX_LEAVES), else coordinate ascent from
`stay` on the same value. With every belief a delta on the true state it scores what the heuristic
scores, so its plan is the heuristic's.

Cost: the heuristic's own search once per agent (rows B x n instead of B) plus, per step, the per-house
expectations ([rows, q, V] for the V distinct joint capabilities, tau of them for the completion part).
"""

from __future__ import annotations

import numpy as np

from core.model import env
from core.model.tables import FIRE
from core.potential.exact import MAX_JOINT, heuristic_problem
from core.potential.heuristic import EPS, SWEEPS, LookaheadPolicy

PREFER = 1e-9  # the planners' tie bonus on the plan's (the optimum's) own house, relative to the values' scale
ROWS_BYTES = 32 * 2**20  # the leaf scores and per-house tables per chunk of rows


class BeliefLookahead:
    """callable(state) -> [B, n, p]: each agent's look-ahead value of each house from its own belief."""

    method = "heuristic"

    def __init__(self, params: env.EnvParams):
        self.params = params
        self.look = LookaheadPolicy(params, heuristic_problem(params))
        self.q = self.look.q
        p, n = params.scenario.houses, params.n
        self.small = self.look.problem is not None and p**n <= MAX_JOINT
        if self.small:
            k, rep, leaf_of = self.look.problem.leaves
            order = np.argsort(self.look.problem.preference[rep], kind="stable")  # preferred leaf first
            self.k, self.rep = k[order], rep[order]
            rank = np.empty(len(order), dtype=np.int64)
            rank[order] = np.arange(len(order))
            self.leaf_rank = rank[leaf_of]  # [A] each joint action's leaf in the sorted order
            self.kvals, kidx = np.unique(self.k.reshape(-1, self.look.D), axis=0, return_inverse=True)
            self.kidx = kidx.reshape(len(self.k), self.q)
            joint = self.look.problem.joint  # [A, n]
            # with_a[i, a] = the joint actions sending agent i to house a
            self.with_a = np.stack([np.stack([np.flatnonzero(joint[:, i] == a) for a in range(p)])
                                    for i in range(n)])  # [n, p, A / p]

    def __call__(self, state: env.EnvState) -> np.ndarray:
        return self.values(state.belief, state.t)

    # ------------------------------------------------------------------ per-house expectations
    def _house_dists(self, belief: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(pi [R, q, M] each state house's (fire, rescue) distribution, pnb [R, q] P(a line neighbour burns)),
        R = B n rows (row b * n + i is agent i of trial b)."""
        B, n, p, D, L = belief.shape
        b = belief.reshape(B * n, p, D, L)
        lv = b[:, : self.q]
        pi = lv[:, :, 0]
        for d in range(1, D):
            pi = (pi[..., :, None] * lv[:, :, d, None, :]).reshape(B * n, self.q, -1)
        cold = b[:, :, FIRE, 0]  # [R, p] P(house not burning)
        both = np.ones((B * n, p))
        both[:, 1:] *= cold[:, :-1]
        both[:, :-1] *= cold[:, 1:]
        return pi, (1.0 - both)[:, : self.q]

    def _expected(self, pi: np.ndarray, pnb: np.ndarray, kv: np.ndarray, t: int):
        """E_h of the heuristic's tables for joint capabilities kv [V, D] at every state house:
        (add [R, q, V], prod [R, q, V, tau] or None)."""
        add, prod = self.look._stats(t)
        c0 = self.look._chain(kv, np.zeros(len(kv), dtype=np.int64))  # [V] the chain with nb = 0; nb = 1 is c0 + 1
        w1 = pnb[:, :, None]
        ea = np.einsum("rqm,vm->rqv", pi, add[c0]) * (1 - w1) + np.einsum("rqm,vm->rqv", pi, add[c0 + 1]) * w1
        if prod is None:
            return ea, None
        w1 = w1[..., None]
        ep = (np.einsum("rqm,vtm->rqvt", pi, prod[c0]) * (1 - w1)
              + np.einsum("rqm,vtm->rqvt", pi, prod[c0 + 1]) * w1)
        return ea, ep

    # ------------------------------------------------------------------ values
    def values(self, belief: np.ndarray, t: int) -> np.ndarray:
        B, n, p = belief.shape[:3]
        out = np.empty((B * n, p))
        tau = self.look.window
        if self.small:
            per = 8 * (len(self.k) * (tau + 2) + 2 * self.look.problem.joint.shape[0]
                       + self.q * len(self.kvals) * 2 * (tau + 1))
        else:
            per = 8 * (4 * n * p + self.q * 2 ** n * 2 * (tau + 1))
        chunk = max(1, ROWS_BYTES // per // n) * n  # whole trials
        flat = belief.reshape(B * n, 1, p, *belief.shape[3:])
        for lo in range(0, B * n, chunk):
            rows = flat[lo: lo + chunk].reshape(-1, 1, *belief.shape[2:])
            agent = np.arange(lo, lo + len(rows)) % n
            pi, pnb = self._house_dists(rows)
            f = self._exhaustive if self.small else self._ascent
            out[lo: lo + len(rows)] = f(pi, pnb, agent, t)
        return out.reshape(B, n, p)

    def _exhaustive(self, pi, pnb, agent, t) -> np.ndarray:
        """[R, p]: every leaf scored under the row's belief; house a's value the best leaf sending agent i there."""
        ea, ep = self._expected(pi, pnb, self.kvals, t)
        R, q = pi.shape[:2]
        v = ea[:, np.arange(q), self.kidx].sum(-1) + self.look._const(t)  # [R, leaves]
        if ep is not None:
            pr = ep[:, 0, self.kidx[:, 0]]  # [R, leaves, tau]
            for h in range(1, q):
                pr = pr * ep[:, h, self.kidx[:, h]]
            v += pr.sum(-1)
        best = (v >= v.max(1, keepdims=True) - EPS).argmax(1)  # the preferred best leaf (leaves sorted so)
        plan = self.look.problem.joint[self.rep[best]]  # [R, n]
        per_joint = v[:, self.leaf_rank]  # [R, A]
        vals = np.take_along_axis(per_joint[:, None, :], self.with_a[agent].reshape(R, 1, -1), 2)
        vals = vals.reshape(R, -1, self.with_a.shape[-1]).max(-1)  # [R, p]
        return vals + _bonus(vals, plan[np.arange(R), agent])

    def _score(self, ea, ep, kidx: np.ndarray, t) -> np.ndarray:
        """[R] the value of per-row joint capabilities kidx [R, q] (indices into the rows' own kv)."""
        R, q = kidx.shape
        r, h = np.arange(R)[:, None], np.arange(q)[None]
        v = ea[r, h, kidx].sum(1) + self.look._const(t)
        if ep is not None:
            v += ep[r, h, kidx].prod(1).sum(-1)
        return v

    def _ascent(self, pi, pnb, agent, t) -> np.ndarray:
        """Coordinate ascent from stay on the belief's look-ahead value; house a's value the plan with agent i at a."""
        p, n, D = self.params.scenario.houses, self.params.n, self.look.D
        R = len(pi)
        caps = self.look.caps  # [n, D]
        # every joint capability one house can have from any subset of agents
        kv = np.array(sorted({tuple(caps[list(s)].sum(0)) for s in _subsets(n)}), dtype=np.int64).reshape(-1, D)
        kv = np.minimum(kv, self.params.tables.kmax)
        K = self.params.tables.kmax + 1
        lut = np.full((K,) * D, -1, dtype=np.int64)  # joint capability -> its index in kv
        lut[tuple(kv.T)] = np.arange(len(kv))
        ea, ep = self._expected(pi, pnb, kv, t)

        def k_of(a):  # [R, n] actions -> [R, q] index into kv
            k = env.joint_capability(a, np.broadcast_to(caps, a.shape + (D,)), p)[:, : self.q]
            return lut[tuple(np.minimum(k, K - 1).transpose(2, 0, 1))]

        a = np.broadcast_to(np.arange(n) % p, (R, n)).copy()
        best = self._score(ea, ep, k_of(a), t)
        for _ in range(SWEEPS):
            moved = False
            for i in range(n):
                for c in range(p):
                    trial = a.copy()
                    trial[:, i] = c
                    v = self._score(ea, ep, k_of(trial), t)
                    better = v > best + EPS
                    if better.any():
                        moved = True
                        a[better, i] = c
                        best = np.where(better, v, best)
            if not moved:
                break
        vals = np.empty((R, p))
        for c in range(p):  # the plan with the row's own agent moved to house c
            trial = a.copy()
            trial[np.arange(R), agent] = c
            vals[:, c] = self._score(ea, ep, k_of(trial), t)
        return vals + _bonus(vals, a[np.arange(R), agent])


def _bonus(vals: np.ndarray, own: np.ndarray) -> np.ndarray:
    """The tie rule: PREFER (relative to the row's own scale: rows stay independent) on the plan's own house."""
    b = np.zeros_like(vals)
    b[np.arange(len(vals)), own] = PREFER * np.maximum(1.0, np.abs(vals).max(1))
    return b


def _subsets(n: int):
    for mask in range(1 << n):
        yield [i for i in range(n) if mask >> i & 1]
