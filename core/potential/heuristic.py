"""A centralised full-information heuristic for teams beyond the exact solver's budget.

Always labelled "heuristic": it is a policy that sees the true levels, not an
optimum, so its score is no bound on what the team could do. Each step, on the
true state, it scores an assignment by the expected discounted system reward of
the next `window` steps if the assignment were held (re-planned every step):
houses move independently, each by its own (fire, rescue) chain under its joint
capability, with the neighbour bit frozen at the current state; the sudden
event is applied at its step. The completion reward's expectation is exact
under that independence: E[R] = w E[fraction at 0] + (1 - w) P(all at 0) with
P(all) the product over houses. Every assignment with distinct joint
capabilities is scored when there are at most MAX_LEAVES of them, else
coordinate ascent from `stay` (each agent in turn moves to its best house given
the others, a few sweeps); batched over the B states of a rollout.
"""

from __future__ import annotations

import numpy as np

from core.model import env
from core.model.tables import FIRE

WINDOW = 10  # look-ahead steps: chosen on tuning teams (docs/model.md, "Potential")
SWEEPS = 3  # coordinate-ascent sweeps over the agents (when there are too many assignments to try all)
MAX_LEAVES = 512  # distinct joint capabilities tried exhaustively
EPS = 1e-12  # a move must gain more than this


class LookaheadPolicy:
    """A core.evaluation.evaluate Policy that reads state.levels (the true state)."""

    def __init__(self, params: env.EnvParams, problem=None, window: int = WINDOW, sweeps: int = SWEEPS):
        """problem: a core.potential.exact.Problem of params to search its leaves exhaustively, or None
        (too many assignments) for coordinate ascent."""
        s, t = params.scenario, params.tables
        self.params, self.window, self.sweeps = params, window, sweeps
        self.q = s.houses if params.aux_active else s.regular
        self.D, self.L, self.K = s.demands, t.levels, t.kmax + 1
        L, D, K = self.L, self.D, self.K
        M = L**D
        if D == 1:
            P = np.broadcast_to(t.fire[:, None], (K, K, 2, L, L))
        else:  # P[kf, kr, nb, (f, r), (f', r')] = fire[kf, nb, f, f'] rescue[kr, f, r, r']
            P = (t.fire[:, None, :, :, None, :, None] * t.rescue[None, :, None, :, :, None, :]).reshape(K, K, 2, M, M)
        self.P = np.ascontiguousarray(np.asarray(P).reshape(K * K * 2, M, M))
        lv = np.stack(np.unravel_index(np.arange(M), (L,) * D), -1)  # [M, D]
        zero = lv == 0
        self.stat_vec = np.stack([zero[:, FIRE], zero[:, -1], zero.all(1), lv[:, FIRE]], -1).astype(float)
        ev = lv.copy()
        ev[:, FIRE] = L - 1
        self.event_of = np.ravel_multi_index(tuple(ev.T), (L,) * D)
        self.caps = params.caps[0]  # [n, D]
        self._tables: dict[tuple[int, int], np.ndarray] = {}
        self.problem = problem

    def _stats(self, t: int) -> tuple[np.ndarray, np.ndarray | None]:
        """Per chain c = (kf, kr, nb) and house state m, over the next tau = 1..window steps of
        decision t (the sudden event at its step): add [C, M], the discounted additive part of the
        reward (partial credit, or -fire), and prod [C, tau, M], (1 - w) γ^(tau-1) P(house all at 0),
        whose product over houses is the completion part (None for negative_fire)."""
        s = self.params.scenario
        H, ev = s.horizon, self.params.sudden_event
        m = min(self.window, H - t)
        tau_ev = ev - t if ev is not None and 1 <= ev - t <= m else None
        key = (m, tau_ev or 0)
        if key not in self._tables:
            out = []
            for tau in range(1, m + 1):
                u = self.stat_vec[None]
                for step in range(tau, 0, -1):  # E_m[v(X_tau)]: steps applied from the last one back
                    if step == tau_ev:
                        u = u[:, self.event_of]  # that step is P, then the event
                    u = self.P @ u
                out.append(u)
            z = np.stack(out, 1)  # [C, tau, M, 4]: P(fire 0), P(rescue 0), P(both 0), E[fire]
            disc = s.discount ** np.arange(m)
            if s.system_reward == "negative_fire":
                self._tables[key] = (-np.einsum("ctm,t->cm", z[..., 3], disc), None)
            else:
                done = z[..., 0] + (z[..., 1] if self.D > 1 else 0)
                add = np.einsum("ctm,t->cm", done, disc) * s.system_w / (s.houses * self.D)
                prod = z[..., 2] * disc[None, :, None]
                self._tables[key] = (add, prod)
        return self._tables[key]

    def _const(self, t: int) -> float:
        """The partial credit of the houses outside the state (always at 0) over the window."""
        s = self.params.scenario
        if s.system_reward == "negative_fire":
            return 0.0
        m = min(self.window, s.horizon - t)
        return s.system_w * (s.houses - self.q) / s.houses * float(np.sum(s.discount ** np.arange(m)))

    def _houses(self, levels: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(m [B, q] each house's (fire, rescue) index, nb [B, q] a line neighbour burns now)."""
        lv = levels[:, : self.q]
        m = np.ravel_multi_index(tuple(lv.reshape(-1, self.D).T), (self.L,) * self.D).reshape(-1, self.q)
        burning = lv[..., FIRE] > 0
        nb = np.zeros_like(burning)
        nb[:, 1:] |= burning[:, :-1]
        nb[:, :-1] |= burning[:, 1:]
        return m, nb.astype(np.int64)

    def _chain(self, k: np.ndarray, nb: np.ndarray) -> np.ndarray:
        K = self.K
        kr = k[..., -1] if self.D > 1 else np.zeros_like(k[..., 0])
        return (np.minimum(k[..., FIRE], K - 1) * K + np.minimum(kr, K - 1)) * 2 + nb

    def score(self, levels: np.ndarray, k: np.ndarray, t: int) -> np.ndarray:
        """[B] the look-ahead value of joint capabilities k [B, q, D] in true states levels [B, p, D]."""
        add, prod = self._stats(t)
        m, nb = self._houses(levels)
        c = self._chain(k, nb)
        v = add[c, m].sum(1) + self._const(t)
        if prod is not None:
            v += prod[c, :, m].prod(1).sum(-1)
        return v

    def _caps_at(self, actions: np.ndarray) -> np.ndarray:
        k = env.joint_capability(actions, np.broadcast_to(self.caps, actions.shape + (self.D,)),
                                 self.params.scenario.houses)
        return k[:, : self.q]

    def _exhaustive(self, levels: np.ndarray, t: int) -> np.ndarray:
        """Every leaf (distinct joint capabilities) scored; ties to the preferred joint action."""
        k, rep, _ = self.problem.leaves
        order = np.argsort(self.problem.preference[rep], kind="stable")
        k, rep = k[order], rep[order]
        kvals, kidx = np.unique(k.reshape(-1, self.D), axis=0, return_inverse=True)
        kidx = kidx.reshape(len(k), self.q)  # [leaves, q] into kvals
        add, prod = self._stats(t)
        m, nb = self._houses(levels)
        B, q = m.shape
        c = self._chain(kvals[None, None], nb[:, :, None])  # [B, q, V]
        house_add = add[c, m[:, :, None]]  # [B, q, V]
        v = house_add[:, np.arange(q), kidx].sum(-1) + self._const(t)  # [B, leaves]
        if prod is not None:
            z = prod[c, :, m[:, :, None]]  # [B, q, V, tau]
            chunk = max(1, 4_000_000 // (B * z.shape[-1]))
            for lo in range(0, len(k), chunk):
                sl = slice(lo, lo + chunk)
                pr = z[:, 0, kidx[sl, 0]]
                for h in range(1, q):
                    pr *= z[:, h, kidx[sl, h]]
                v[:, sl] += pr.sum(-1)
        # argmax of v, ties (within EPS of the best) to the earliest = most preferred leaf
        top = v.max(1, keepdims=True)
        return self.problem.joint[rep[(v >= top - EPS).argmax(1)]]

    def _ascent(self, levels: np.ndarray, t: int) -> np.ndarray:
        """Coordinate ascent from stay: each agent in turn to its best house given the others."""
        p, n = self.params.scenario.houses, self.params.n
        B = len(levels)
        a = np.broadcast_to(np.arange(n) % p, (B, n)).copy()
        return ascend(a, lambda x: self.score(levels, self._caps_at(x), t), p, self.sweeps)

    def __call__(self, state: env.EnvState, t: int) -> np.ndarray:
        if self.problem is not None:
            return self._exhaustive(state.levels, t)
        return self._ascent(state.levels, t)


def ascend(a: np.ndarray, score, p: int, sweeps: int) -> np.ndarray:
    """Coordinate ascent of the rows' joint plans a [R, n] (in place, returned): each agent in turn to the
    house of p that raises score(plans) [R] by more than EPS, up to `sweeps` passes or until none moves.
    The look-ahead heuristic on the true state and the planner's on each belief share it."""
    n = a.shape[1]
    best = score(a)
    for _ in range(sweeps):
        moved = False
        for i in range(n):
            for c in range(p):
                trial = a.copy()
                trial[:, i] = c
                v = score(trial)
                better = v > best + EPS
                if better.any():
                    moved = True
                    a[better, i] = c
                    best = np.where(better, v, best)
        if not moved:
            break
    return a
