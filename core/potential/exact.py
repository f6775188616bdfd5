"""The team's potential: the exact centralised, fully observable optimum of (scenario, team).

A planner that sees the true levels of every house and assigns every agent each
step solves a finite-horizon MDP over the joint state (every active house's
level per demand). Backward induction over it, on the very tables and step
order of core.model.env (`step`, `transition`, `system_reward`) and the score of
core.evaluation.evaluate.rollout, Σ_{t<h} γ^t R(levels after step t+1):

    W_{t+1}(s') = R(E(s')) + γ V_{t+1}(E(s'))   E = the sudden event if step t+1 is its step
    Q_t(s, a)   = Σ_{s'} Π_h P_h(s'_h | s_h, nb_h(s), k_h(a)) W_{t+1}(s'),   V_t = max_a Q_t

Batched, with no loop over states: houses transition independently given the current state, so Q
is contracted one house axis at a time (`_contract`): the house's next level is summed out by one
[M, X M] matrix product (M = L^D levels of a house; the product of its fire and rescue rows; dense
products in torch beat the sparse gathers 3-10x).
The neighbour bit nb_h (a line neighbour's current fire > 0) couples houses:
house h's bit about house h+1 stays a pending axis of size X = 2 until house
h+1's current level is indexed, then the next product resolves it (only its
column block x = "house h+1 burns" is nonzero). Joint actions enter only
through the joint capabilities (k_fire, k_rescue) per house, so actions with
equal capabilities everywhere are one leaf, and leaves sharing a prefix of
houses share those contractions (a trie walked depth first). Float64.

Budget (`MAX_STATES`, `MAX_JOINT`, `MAX_WORK`): states S = (L^D)^q for the q
houses in the state (regular ones, and auxiliary ones when active) at most
400 000, joint actions p^n at most 4096, work = S x contractions per step x
horizon at most 4e9. It covers 3 houses with up to 4 agents and 4 houses with
3 agents (L = 5, fire and rescue). Memory: the policy table (h x S int16) and
the float64 arrays of 2 S along one trie path: measured 11-15 MiB at 3 houses,
130-175 MiB at 4 (docs/performance.md, with the times: 0.2-0.5 s of CPU for
3 houses x 3 agents at h = 30, 9-25 s for 4 x 3). Beyond the budget,
core.potential.heuristic plans on the true state by look-ahead: labelled
"heuristic", never a bound.
"""

from __future__ import annotations

import itertools
import time
from collections.abc import Callable
from contextlib import contextmanager
from dataclasses import dataclass, replace
from functools import cached_property

import numpy as np
import torch

from core.model import env
from core.model.tables import FIRE, RESCUE, initial_table
from core.potential.heuristic import MAX_LEAVES, LookaheadPolicy
from core.spec.specs import ScenarioSpec, TeamSpec

MAX_STATES = 400_000  # 25^4 = 390 625: 4 houses with fire and rescue 0..4
MAX_WORK = 4e9  # S x contractions x horizon; 4 houses x 3 distinct agents x h 30 is 1.9e9
MAX_JOINT = 4096  # joint actions enumerated for the exact solver
TIE = 1e-12  # Q-values this close count as equal: the more preferred action is taken


@dataclass(frozen=True)
class Problem:
    """The fully observable MDP that core.model.env simulates for row 0 of `params`."""

    params: env.EnvParams

    @property
    def scenario(self) -> ScenarioSpec:
        return self.params.scenario

    @cached_property
    def dims(self) -> tuple[int, int, int, int, int]:
        """(q houses in the state, D, L, M = L^D per house, S states)."""
        s = self.scenario
        q = s.houses if self.params.aux_active else s.regular
        L, D = self.params.tables.levels, s.demands
        return q, D, L, L**D, (L**D) ** q

    @property
    def states(self) -> int:
        return self.dims[4]

    @cached_property
    def joint(self) -> np.ndarray:
        """[A, n] every joint action (agent i's house), lexicographic."""
        p, n = self.scenario.houses, self.params.n
        if p**n > MAX_JOINT:
            raise ValueError(f"{p}^{n} joint actions: more than {MAX_JOINT}")
        return np.array(list(itertools.product(range(p), repeat=n)), dtype=np.int64).reshape(-1, n)

    @cached_property
    def preference(self) -> np.ndarray:
        """[A] rank of each joint action among equally good ones: fewest agents sharing a house,
        then fewest away from `stay` (agent i at house i mod p), then lowest index. So the policy
        shares a house only when every optimal action does."""
        a, p = self.joint, self.scenario.houses
        distinct = np.array([len(set(r)) for r in a.tolist()])
        moved = (a != np.arange(a.shape[1]) % p).sum(1)
        return np.lexsort((np.arange(len(a)), moved, a.shape[1] - distinct)).argsort()

    @cached_property
    def leaves(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(k [leaves, q, D] joint capabilities per state house, rep [leaves] the most preferred
        joint action with them, leaf_of [A]), leaves in lexicographic order of k."""
        q = self.dims[0]
        k = env.joint_capability(self.joint, np.broadcast_to(self.params.caps[0], self.joint.shape + (
            self.scenario.demands,)), self.scenario.houses)[:, :q]
        k = np.minimum(k, self.params.tables.kmax)
        uniq, leaf_of = np.unique(k.reshape(len(k), -1), axis=0, return_inverse=True)
        leaf_of = leaf_of.reshape(-1)
        rep = np.full(len(uniq), -1)
        for a in np.argsort(self.preference)[::-1]:  # ascending preference written last: most preferred wins
            rep[leaf_of[a]] = a
        return uniq.reshape(len(uniq), q, -1), rep, leaf_of

    @cached_property
    def contractions(self) -> int:
        """House contractions per backward step: the nodes of the trie of leaf prefixes."""
        k = self.leaves[0].reshape(len(self.leaves[0]), -1)
        D = self.dims[1]
        return sum(len(np.unique(k[:, : (h + 1) * D], axis=0)) for h in range(self.dims[0]))

    @property
    def work(self) -> int:
        """What a solve costs: states x contractions per step x horizon (MAX_WORK bounds it; the API's
        request bound too). Raises ValueError beyond MAX_JOINT joint actions."""
        return self.states * self.contractions * self.scenario.horizon

    def fits(self) -> bool:
        s = self.scenario
        if s.houses ** self.params.n > MAX_JOINT or self.states > MAX_STATES:
            return False
        return self.work <= MAX_WORK

    @cached_property
    def level_table(self) -> np.ndarray:
        """[S, q, D] int8: the levels of every state index (C order over houses, then demands)."""
        q, D, L, _, S = self.dims
        return np.stack(np.unravel_index(np.arange(S), (L,) * (q * D)), -1).reshape(S, q, D).astype(np.int8)

    def index(self, levels: np.ndarray) -> np.ndarray:
        """State index of true levels [B, p, D] (houses outside the state are 0 by construction)."""
        q, D, L, _, _ = self.dims
        flat = np.asarray(levels)[:, :q, :].reshape(len(levels), -1)
        return np.ravel_multi_index(tuple(flat.T), (L,) * (q * D)) if q * D else np.zeros(len(levels), int)

    @cached_property
    def reward(self) -> np.ndarray:
        """[S] the system reward of every state, as core.model.env.system_reward computes it."""
        q, D, L, _, S = self.dims
        p = self.scenario.houses
        levels = np.zeros((S, p, D), dtype=np.int64)
        levels[:, :q] = self.level_table
        return env.system_reward(levels, self.scenario)

    @cached_property
    def event(self) -> np.ndarray:
        """[S] the state index after the sudden event (every fire in the state at the top)."""
        lv = self.level_table.astype(np.int64)
        lv[:, :, FIRE] = self.dims[2] - 1
        return self.index(lv)

    def initial(self, heavy: bool | None = None) -> np.ndarray:
        """[S] b⁰ over states: the initial table per regular demand, active auxiliary houses at the top."""
        q, D, L, _, _ = self.dims
        init = initial_table(self.scenario, heavy)
        b = np.ones(1)
        for h in range(q):
            for d in range(D):
                row = init[d] if h < self.scenario.regular else np.eye(L)[L - 1]
                b = np.multiply.outer(b, row).reshape(-1)
        return b

    def _matrix(self, kf: int, kr: int, nb: int, X: int) -> np.ndarray:
        """[M, X M] one house's transition from (current fire, rescue) to (pending bit, next fire,
        next rescue): only the column block x = "this house burns now" is nonzero when X = 2."""
        key = (kf, kr, nb, X)
        if key not in self._mats:
            t = self.params.tables
            _, D, L, M, _ = self.dims
            T = t.fire[kf, nb] if D == 1 else np.einsum("fa,frb->frab", t.fire[kf, nb], t.rescue[kr]).reshape(M, M)
            full = np.zeros((M, X, M))
            x = (np.arange(M) // (M // L) > 0).astype(int) if X == 2 else np.zeros(M, int)
            full[np.arange(M), x] = T
            self._mats[key] = torch.from_numpy(full.reshape(M, X * M))
        return self._mats[key]

    @cached_property
    def _mats(self) -> dict:
        return {}

    def _through(self, G: np.ndarray, kf: int, kr: int, nbs: tuple[int, ...]) -> np.ndarray:
        """The house's transition for each neighbour bit in nbs: G [a, X M, Bn] -> [a, len(nbs) M, Bn]."""
        a, K, Bn = G.shape
        T = self._matrix(kf, kr, nbs[0], K // self.dims[3])
        if len(nbs) > 1:
            T = torch.cat([T] + [self._matrix(kf, kr, nb, K // self.dims[3]) for nb in nbs[1:]])
        g = torch.from_numpy(G)
        if Bn == 1:
            return torch.matmul(g.reshape(a, K), T.T).numpy().reshape(a, -1, 1)
        if a == 1:
            return torch.matmul(T, g[0]).numpy().reshape(1, -1, Bn)
        return torch.matmul(T, g).numpy()

    def _contract(self, G: np.ndarray, h: int, kf: int, kr: int) -> np.ndarray:
        """House h's next level summed out. G [A = M^h, X M, M^(q-h-1)]: houses < h current, houses >= h
        next, X = 2 the pending bit "house h burns now" of house h-1. Returns [A M, X' M, M^(q-h-2)]
        with X' = 2 the pending bit "house h+1 burns now" of house h (nb_h = left burns | that bit)."""
        q, D, L, M, _ = self.dims
        A, K, Bn = G.shape
        left, right = h > 0, h < q - 1
        if not left:
            Y = self._through(G, kf, kr, (0, 1) if right else (0,))  # [1, X' M, Bn]: nb_0 is the bit alone
            out = Y.reshape(len(Y[0]) // M, M, Bn).transpose(1, 0, 2)
        else:
            out = np.empty((A, M, 2 if right else 1, Bn))
            out[:] = self._through(G, kf, kr, (1,))[:, :, None]
            # Only states where house h-1's fire is 0 see nb = the pending bit alone.
            cold = np.ascontiguousarray(G.reshape(A // M, L, M // L, K, Bn)[:, 0]).reshape(A // L, K, Bn)
            view = out.reshape(A // M, L, M // L, M, out.shape[2], Bn)[:, 0, :, :, 0]
            view[...] = self._through(cold, kf, kr, (0,)).reshape(view.shape)
        X2 = out.shape[-2] if not left else out.shape[2]
        return np.ascontiguousarray(out).reshape(A * M, X2 * M, Bn // M) if right else out.reshape(A * M, 1, 1)

    @cached_property
    def trie(self) -> list:
        """[(kf, kr, children)] down the houses; at depth q a child list is the leaf id."""
        k = self.leaves[0]
        q, D = self.dims[:2]

        def build(h, ids):
            if h == q:
                return int(ids[0])
            keys = k[ids, h]
            return [(int(kv[FIRE]), int(kv[RESCUE]) if D > 1 else 0, build(h + 1, ids[(keys == kv).all(1)]))
                    for kv in np.unique(keys, axis=0)]

        return build(0, np.arange(len(k)))

    def backup(self, W: np.ndarray):
        """Yield (leaf, Q [S]) for every leaf: Q(s, leaf) = E[W(s') | s, leaf], depth first over the trie."""
        M = self.dims[3]

        def walk(G, h, nodes):
            for kf, kr, child in nodes:
                Gc = self._contract(G, h, kf, kr)
                if isinstance(child, int):
                    yield child, Gc.reshape(-1)
                else:
                    yield from walk(Gc, h + 1, child)

        yield from walk(W.reshape(1, M, -1), 0, self.trie)

    def target(self, V: np.ndarray, t: int) -> np.ndarray:
        """W_{t+1}: reward plus discounted value of the state after step t+1 (and its sudden event)."""
        W = self.reward + self.scenario.discount * V
        ev = self.params.sudden_event
        return W[self.event] if ev is not None and t + 1 == ev else W


@dataclass
class Solution:
    problem: Problem
    V0: np.ndarray  # [S] value of every state at t = 0
    policy: np.ndarray | None  # [h, S] int16 joint action index (None for a policy evaluation)
    seconds: float  # wall time
    cpu_seconds: float = 0.0  # this process's CPU time (steadier than wall time on a shared machine)
    values: np.ndarray | None = None  # [h + 1, S] V_t of every state (V_h = 0): Q*_t follows by one backup

    def value(self, heavy: bool | None = None) -> float:
        """Expected value from b⁰ (the scenario's start, or random / heavy)."""
        return float(self.problem.initial(heavy) @ self.V0)


@contextmanager
def one_thread():
    """torch on one thread for the solver's small products (a second thread only spins: docs/performance.md)."""
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        yield
    finally:
        torch.set_num_threads(before)


StepFn = Callable[[int, np.ndarray, np.ndarray], None]  # (t, Q [leaves, S] of every leaf, policy[t])


def solve(problem: Problem, on_step: StepFn | None = None) -> Solution:
    """Backward induction: V_t = max over joint actions, the policy an optimal joint action per (t, s).
    `on_step`, if given, sees every leaf's Q_t after step t (core.potential.planner reads its tables from
    them in the same pass; [leaves, S] float64 held per step)."""
    with one_thread():
        return _solve(problem, on_step)


def _solve(problem: Problem, on_step: StepFn | None = None) -> Solution:
    t0, c0 = time.perf_counter(), time.process_time()
    S, H = problem.states, problem.scenario.horizon
    _, rep, _ = problem.leaves
    # Argmax of Q - TIE * rank: exact ties go to the most preferred action, near-ties within TIE too.
    penalty = TIE * problem.preference[rep] / max(1, len(problem.joint))
    policy = np.empty((H, S), dtype=np.int16)
    values = np.zeros((H + 1, S))
    V = values[H]
    kept = None if on_step is None else np.empty((len(rep), S))
    for t in reversed(range(H)):
        W = problem.target(V, t)
        best = np.full(S, -np.inf)
        best_p = np.full(S, -np.inf)
        chosen = np.zeros(S, dtype=np.int16)
        for leaf, Q in problem.backup(W):
            np.maximum(best, Q, out=best)
            Qp = Q - penalty[leaf]
            chosen[Qp > best_p] = leaf
            np.maximum(best_p, Qp, out=best_p)
            if kept is not None:
                kept[leaf] = Q
        V = values[t] = best
        policy[t] = rep[chosen]
        if on_step is not None:
            on_step(t, kept, policy[t])
    return Solution(problem, V, policy, time.perf_counter() - t0, time.process_time() - c0, values)


class OptimalPolicy:
    """A core.evaluation.evaluate Policy reading the TRUE state (state.levels): the solution's joint action."""

    def __init__(self, solution: Solution):
        self.solution = solution

    def __call__(self, state: env.EnvState, t: int) -> np.ndarray:
        pb = self.solution.problem
        return pb.joint[self.solution.policy[t, pb.index(state.levels)].astype(np.int64)]


def solved(params: env.EnvParams, on_step: StepFn | None = None) -> Solution | None:
    """The exact solution of the env `params` simulates (row 0), cached in-process; None beyond the
    budget. The solution does not depend on the start, so random and heavy share it. `on_step` is passed to
    `solve` when it is solved now (not when cached)."""
    key = _key(params)
    if key not in _SOLVED:
        pb = Problem(first_row(params))
        if not pb.fits():
            return None
        sol = solve(pb, on_step)
        while _SOLVED and (len(_SOLVED) >= _SOLVED_MAX or sum(_nbytes(x) for x in _SOLVED.values())
                           + _nbytes(sol) > _SOLVED_BYTES):
            _SOLVED.pop(next(iter(_SOLVED)))
        _SOLVED[key] = sol
    return _SOLVED[key]


def first_row(params: env.EnvParams) -> env.EnvParams:
    """The params of row 0's team alone (one row)."""
    return replace(params, **{f: getattr(params, f)[:1] for f in ("caps", "sensing", "comm", "u", "b_th", "w")})


_SOLVED: dict[tuple, Solution] = {}  # h x S int16 policy, (h + 1) x S float64 values: 4 MB at 3 houses, 120 at 4
_SOLVED_MAX, _SOLVED_BYTES = 8, 512 * 2**20


def _nbytes(sol: Solution) -> int:
    return sum(a.nbytes for a in (sol.V0, sol.policy, sol.values) if a is not None)


def _key(params: env.EnvParams) -> tuple:
    return params.scenario, params.caps[0].tobytes(), params.aux_active, params.sudden_event


def is_cached(params: env.EnvParams) -> bool:
    return _key(params) in _SOLVED


def optimum_policy(params: env.EnvParams):
    """The team's potential as a Policy on the true state: the exact optimum when it fits the budget,
    else the look-ahead heuristic (core.potential.heuristic)."""
    sol = solved(params)
    if sol is not None:
        return OptimalPolicy(sol)
    return LookaheadPolicy(params, heuristic_problem(params))


def heuristic_problem(params: env.EnvParams) -> Problem | None:
    """The Problem whose leaves the heuristic tries exhaustively, or None if there are too many."""
    pb = Problem(params)
    small = params.scenario.houses ** params.n <= MAX_JOINT and len(pb.leaves[1]) <= MAX_LEAVES
    return pb if small else None


def problem_for(scenario: ScenarioSpec, team: TeamSpec, *, evaluation: bool = True, heavy: bool | None = None,
                auxiliary: bool | None = None, sudden_event: int | None = None) -> Problem:
    """The Problem of the env core.model.env.make_params builds for these arguments."""
    return Problem(env.make_params(scenario, team, 1, evaluation=evaluation, heavy=heavy,
                                   auxiliary=auxiliary, sudden_event=sudden_event))
