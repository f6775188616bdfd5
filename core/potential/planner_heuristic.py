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
import torch

from core.model import env, kernels
from core.model.tables import FIRE
from core.potential.exact import MAX_JOINT, heuristic_problem, one_thread
from core.potential.heuristic import EPS, SWEEPS, LookaheadPolicy, ascend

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
            self.lex = lexicographic(self.kidx)
            joint = self.look.problem.joint  # [A, n]
            # can[i, a, l]: some joint action of leaf l sends agent i to house a
            self.can = np.zeros((n, p, len(self.k)), dtype=bool)
            self.can[np.arange(n)[None, :], joint, self.leaf_rank[:, None]] = True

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
        (add [R, q, V], prod [R, q, V, tau] or None); matrix products over the house's M levels."""
        add, prod = self.look._stats(t)
        c0 = self.look._chain(kv, np.zeros(len(kv), dtype=np.int64))  # [V] the chain with nb = 0; nb = 1 is c0 + 1
        R, q, M = pi.shape
        V = len(kv)
        w1 = pnb.reshape(R * q, 1)
        with one_thread():  # small products: numpy's threaded BLAS spins on a busy machine (0.3 GFLOP/s measured)
            flat = torch.from_numpy(np.ascontiguousarray(pi).reshape(R * q, M))

            def mean(table):  # [V, X, M] -> [R q, V X]: each row's expectation of each (capability, ...) entry
                return (flat @ torch.from_numpy(table.reshape(-1, M)).T).numpy()

            ea = mean(add[c0]) * (1 - w1) + mean(add[c0 + 1]) * w1
            if prod is None:
                return ea.reshape(R, q, V), None
            ep = mean(prod[c0]) * (1 - w1) + mean(prod[c0 + 1]) * w1
        return ea.reshape(R, q, V), ep.reshape(R, q, V, prod.shape[1])

    # ------------------------------------------------------------------ values
    def values(self, belief: np.ndarray, t: int) -> np.ndarray:
        B, n, p = belief.shape[:3]
        out = np.empty((B * n, p))
        tau = self.look.window
        if self.small:  # the leaf values (and the numpy path's [leaves, tau] products and [p, leaves] mask)
            per = 8 * (len(self.k) * (tau + 2 + p) + self.q * len(self.kvals) * 2 * (tau + 1))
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
        R = len(pi)
        fast = kernels.enabled()
        const = self.look._const(t)
        v = _leaf_values(ea, ep, self.lex, const) if fast else leaf_values_numpy(ea, ep, self.kidx, const)
        best = (v >= v.max(1, keepdims=True) - EPS).argmax(1)  # the preferred best leaf (leaves sorted so)
        plan = self.look.problem.joint[self.rep[best]]  # [R, n]
        vals = (_house_max if fast else house_max_numpy)(v, agent, self.can)  # [R, p]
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

        a = ascend(np.broadcast_to(np.arange(n) % p, (R, n)).copy(), lambda x: self._score(ea, ep, k_of(x), t), p,
                   SWEEPS)
        vals = np.empty((R, p))
        for c in range(p):  # the plan with the row's own agent moved to house c
            trial = a.copy()
            trial[np.arange(R), agent] = c
            vals[:, c] = self._score(ea, ep, k_of(trial), t)
        return vals + _bonus(vals, a[np.arange(R), agent])


def leaf_values_numpy(ea: np.ndarray, ep: np.ndarray | None, kidx: np.ndarray, const: float) -> np.ndarray:
    """[R, leaves]: the look-ahead value of every leaf (its capabilities kidx [leaves, q] into the rows'
    per-house tables ea [R, q, V], ep [R, q, V, tau]), as core.potential.heuristic scores a state's leaves."""
    q = kidx.shape[1]
    v = ea[:, np.arange(q), kidx].sum(-1) + const
    if ep is not None:
        pr = ep[:, 0, kidx[:, 0]]  # [R, leaves, tau]
        for h in range(1, q):
            pr = pr * ep[:, h, kidx[:, h]]
        v += pr.sum(-1)
    return v


def house_max_numpy(v: np.ndarray, agent: np.ndarray, can: np.ndarray) -> np.ndarray:
    """[R, p]: per row, the best leaf value among the leaves that can send the row's agent to each house."""
    return np.where(can[agent], v[:, None, :], -np.inf).max(-1)


def _leaf_values_py(eat, ept, kidx, first, slot, const, has_ep):  # compiled by numba: leaf_values_numpy
    """The same sums, the leaves in lexicographic order of kidx so each shares its prefix of houses with the
    one before (a trie walked in order): leaf l recomputes its running sum and product from house first[l] on
    (1121 house products instead of 2640 for Fig. 5's 330 leaves) and is written to row slot[l] of the
    [leaves, R] result. The tables come rows last (eat [q, V, R], ept [q, V, tau, R]) so every step is one
    loop over the rows, which the compiler vectorises (2x the rows-outer loop on Fig. 5's tables); each row's
    operations are those of leaf_values_numpy in the same order."""
    q, _, R = eat.shape
    Lf, tau = kidx.shape[0], ept.shape[2]
    out = np.empty((Lf, R))
    add = np.empty((q, R))
    pr = np.empty((q, tau, R))
    c = np.empty(R)
    for lf in range(Lf):
        for h in range(first[lf], q):
            j = kidx[lf, h]
            if h == 0:
                for r in range(R):
                    add[0, r] = eat[0, j, r]
                if has_ep:
                    for k in range(tau):
                        for r in range(R):
                            pr[0, k, r] = ept[0, j, k, r]
            else:
                for r in range(R):
                    add[h, r] = add[h - 1, r] + eat[h, j, r]
                if has_ep:
                    for k in range(tau):
                        for r in range(R):
                            pr[h, k, r] = pr[h - 1, k, r] * ept[h, j, k, r]
        o = slot[lf]
        for r in range(R):
            out[o, r] = add[q - 1, r] + const
        if has_ep:
            for r in range(R):
                c[r] = 0.0
            for k in range(tau):
                for r in range(R):
                    c[r] += pr[q - 1, k, r]
            for r in range(R):
                out[o, r] += c[r]
    return out


def _house_max_py(v, agent, can):  # compiled by numba: house_max_numpy without the [R, p, leaves] temporary
    R, Lf = v.shape
    p = can.shape[1]
    out = np.full((R, p), -np.inf)
    for r in range(R):
        i = agent[r]
        for a in range(p):
            best = -np.inf
            for lf in range(Lf):
                if can[i, a, lf] and v[r, lf] > best:
                    best = v[r, lf]
            out[r, a] = best
    return out


_JIT: dict = {}


def _jitted(name: str):
    if name not in _JIT:
        import numba

        _JIT[name] = numba.njit(cache=True, nogil=True, error_model="numpy")(globals()[name])
    return _JIT[name]


def _leaf_values(ea, ep, lex, const):
    """leaf_values_numpy by the kernel; lex = (kidx in lexicographic order, first differing house, column)."""
    has = ep is not None
    ept = np.ascontiguousarray(ep.transpose(1, 2, 3, 0)) if has else np.zeros((1, 1, 1, ea.shape[0]))
    eat = np.ascontiguousarray(ea.transpose(1, 2, 0))
    return np.ascontiguousarray(_jitted("_leaf_values_py")(eat, ept, *lex, float(const), has).T)


def lexicographic(kidx: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(kidx sorted lexicographically, each row's first house differing from the row before (0 for the
    first), each sorted row's original index): the trie order _leaf_values_py walks."""
    order = np.lexsort(kidx.T[::-1])
    k = np.ascontiguousarray(kidx[order])
    first = np.zeros(len(k), dtype=np.int64)
    if len(k) > 1:
        diff = k[1:] != k[:-1]
        first[1:] = np.where(diff.any(1), diff.argmax(1), k.shape[1] - 1)  # a repeat: recompute the last house
    return k, first, order.astype(np.int64)


def _house_max(v, agent, can):
    return _jitted("_house_max_py")(v, agent.astype(np.int64), can)


def _bonus(vals: np.ndarray, own: np.ndarray) -> np.ndarray:
    """The tie rule: PREFER (relative to the row's own scale: rows stay independent) on the plan's own house."""
    b = np.zeros_like(vals)
    b[np.arange(len(vals)), own] = PREFER * np.maximum(1.0, np.abs(vals).max(1))
    return b


def _subsets(n: int):
    for mask in range(1 << n):
        yield [i for i in range(n) if mask >> i & 1]
