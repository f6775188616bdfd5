"""The planner: each agent decides alone, from its own belief, by QMDP on the exact potential's Q-values.

Every step t each agent i values each house a it could go to as

    v_i(a) = E_{s ~ b_i}[ Q*_t(s, (a, π*_{-i}(s))) ]

Q*_t and π*_t are the exact potential's Q-values and optimal joint action (core.potential.exact), the
expectation runs over the joint state with the per-house, per-demand marginals of b_i (the belief
htlab's env already keeps, `EnvState.belief` [B, n, p, D, L]) taken as independent, and the teammates
are assumed to play their part of the optimum in each state: QMDP (Littman, Cassandra & Kaelbling
1995), made decentralised. It knows the model (the tables the solution is computed from) but never
the state, and nothing of what its teammates believe or do beyond the messages its belief already
took in: the information a learned agent has. Rational agents take the argmax, noisy-rational ones
sample Eq. 7 on these values with their own θ (core.evaluation.evaluate.planner_policy: the same
uniforms and decision rule as a learned team).

Tie rule. A belief that puts all its mass on one state s makes v_i(a) = Q*_t(s, (a, π*_{-i}(s))),
whose maximum V*_t(s) is reached at a = π*_i(s) and sometimes elsewhere too (houses already done);
several agents each taking another tied house need not be optimal together. So the tables add
`prefer` x [a = π*_i(s)] (prefer = PREFER x max(1, max |V*|), PREFER = 1e-9, far above the sums'
rounding and below any difference that matters): equal values go to the house most likely the
optimum's own choice under the belief, then to the lowest house (core.model.policies.decide). With
every belief a delta on the true state the planner plays the optimum exactly.

Tables (`DeviationTables`). The step-t slice [n, p, S]: one backup of W_{t+1} = R + γ V_{t+1}
(Solution.values) gives every leaf's Q over all S states (Problem.backup), and entry (i, a, s) is the
leaf of joint action (a, π*_{-i}(s)) at s. A team not solved yet gets its tables in the solver's own
pass (`tables_for`: exact.solve's on_step hands over every leaf's Q each step), else from one more
backward pass over its values. Memory 8 h n p S bytes (float64): 34 MiB for 3 houses x 3
agents at h = 30 (S = 15 625), 45 MiB for 3 x 4, but 1.05 GiB for 4 houses x 3 agents (S = 390 625).
The whole table is kept when it fits TABLE_BYTES (256 MiB); beyond, each step's slice is recomputed
from values[t+1] when the rollout reaches it (one backup per step, 1/h of the solver's work; 36 MiB for
4 x 3), so memory stays at one slice and the cost per rollout is about one more solve.
docs/performance.md ("The planner") has the measured costs.

Expectation (`expectation`). The table's S = (L^D)^q states are q·D axes of L levels (the order of
Problem.index). The axes are contracted in two blocks rather than one at a time: the outer product of
the marginals of the last m2 axes (L^m2 numbers per row and agent) is contracted with the table by
one batched matrix product per step over agents ([p L^m1, L^m2] x [L^m2, rows]), then the first m1
axes' outer product elementwise. The same sums as m successive per-axis contractions, but the
intermediate is p L^m1 numbers per row instead of p S / L, so it stays in cache (a per-axis first
contraction writes and reads back p S / L numbers per row and agent: memory-bound). Rows are chunked
so the intermediates stay under CHUNK_BYTES. Stacked teams (`Stacked`, rows team-major as
core.model.env.make_params lays them out) each read their own tables; within a team, agents and rows
are batched. torch on one thread: float64 throughout, and the same sums whatever else is in the batch.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np
import torch

from core.model import env
from core.potential import exact
from core.potential.exact import Problem, Solution, one_thread
from core.potential.planner_heuristic import PREFER, BeliefLookahead

PLANNER = "planner"
KNOWS = "knows the model, decides from its own belief"  # shown wherever the planner is (beside the potential's
POTENTIAL_KNOWS = "knows the state"  # ...)
TABLE_BYTES = 256 * 2**20  # a whole [h, n, p, S] table is kept when it fits; else one step's slice at a time
CHUNK_BYTES = 32 * 2**20  # the contraction's intermediates per chunk of rows


def _need(problem: Problem, policy_t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(need [n, p, S] the leaf of joint action (a, π*_{-i}(s)) for every entry, best [S, n] π*_t)."""
    n, p = problem.params.n, problem.scenario.houses
    _, _, leaf_of = problem.leaves
    best = problem.joint[policy_t.astype(np.int64)]  # [S, n] the optimal joint action
    weight = p ** np.arange(n - 1, -1, -1)  # joint action index: agent 0 most significant (itertools.product)
    own = best @ weight  # [S]
    dev = own[None, None, :] + (np.arange(p)[None, :, None] - best.T[:, None, :]) * weight[:, None, None]
    return leaf_of[dev], best


def _own(best: np.ndarray, p: int) -> np.ndarray:
    """[n, p, S] bool: house a is agent i's part of the optimum at s."""
    return best.T[:, None, :] == np.arange(p)[None, :, None]


def gather(problem: Problem, Q: np.ndarray, policy_t: np.ndarray, bonus: float) -> np.ndarray:
    """[n, p, S] from every leaf's Q [leaves, S] at step t (and π*_t): entry (i, a, s) = Q of the leaf of
    (a, π*_{-i}(s)) at s, plus `bonus` on the optimum's own house."""
    need, best = _need(problem, policy_t)
    out = Q[need, np.arange(problem.states)]
    out += bonus * _own(best, problem.scenario.houses)
    return out


def deviations(problem: Problem, solution: Solution, t: int, bonus: float | None = None) -> np.ndarray:
    """[n, p, S] Q*_t(s, (a, π*_{-i}(s))) + bonus x [a = π*_i(s)] for every state (bonus default
    `prefer(solution)`): one backup of W_{t+1}, each entry read from the leaf of its joint action."""
    S, n, p = problem.states, problem.params.n, problem.scenario.houses
    _, rep, _ = problem.leaves
    b = prefer(solution) if bonus is None else bonus
    backup = problem.backup(problem.target(solution.values[t + 1], t))
    if 8 * len(rep) * S <= CHUNK_BYTES:  # every leaf's Q at once, then one gather
        Q = np.empty((len(rep), S))
        for leaf, q in backup:
            Q[leaf] = q
        return gather(problem, Q, solution.policy[t], b)
    # 4 houses: each leaf's entries as one run of a (radix) sort by leaf
    need, best = _need(problem, solution.policy[t])
    flat = need.reshape(-1).astype(np.int16 if len(rep) < 2**15 else np.int64)
    order = np.argsort(flat, kind="stable")
    bounds = np.searchsorted(flat[order], np.arange(len(rep) + 1))
    out = np.empty(n * p * S)
    for leaf, q in backup:
        pos = order[bounds[leaf]: bounds[leaf + 1]]
        out[pos] = q[pos % S]
    out = out.reshape(n, p, S)
    out += b * _own(best, p)
    return out


def prefer(solution: Solution) -> float:
    """The tie rule's bonus: PREFER relative to the largest |V*_t| (the values' scale)."""
    return PREFER * max(1.0, float(np.abs(solution.values).max()))


def table_bytes(problem: Problem) -> int:
    """Bytes of the whole [h, n, p, S] float64 table."""
    return 8 * problem.scenario.horizon * problem.params.n * problem.scenario.houses * problem.states


@dataclass
class DeviationTables:
    """The planner's per-step tables of one team: whole when they fit TABLE_BYTES, else step by step."""

    solution: Solution
    whole: np.ndarray | None = None  # [h, n, p, S], or None: recomputed per step
    bonus: float = 0.0  # prefer(solution)
    _last: tuple[int, np.ndarray] | None = field(default=None, repr=False)

    @classmethod
    def build(cls, solution: Solution, budget: int = TABLE_BYTES) -> DeviationTables:
        pb, bonus = solution.problem, prefer(solution)
        if table_bytes(pb) > budget:
            return cls(solution, None, bonus)
        whole = np.empty((pb.scenario.horizon, pb.params.n, pb.scenario.houses, pb.states))
        with one_thread():
            for t in range(pb.scenario.horizon):
                whole[t] = deviations(pb, solution, t, bonus)
        return cls(solution, whole, bonus)

    @property
    def kept(self) -> bool:
        return self.whole is not None

    def at(self, t: int) -> np.ndarray:
        """[n, p, S] step t's slice (the last one recomputed is kept: every row of a rollout reads it)."""
        if self.whole is not None:
            return self.whole[t]
        if self._last is None or self._last[0] != t:
            with one_thread():
                self._last = (t, deviations(self.solution.problem, self.solution, t, self.bonus))
        return self._last[1]

    @property
    def nbytes(self) -> int:
        return 0 if self.whole is None else self.whole.nbytes


def _outer(marg: torch.Tensor) -> torch.Tensor:
    """[R, m, L] marginals -> [R, L^m] their product over the m axes (the first axis most significant)."""
    R, m, L = marg.shape
    w = torch.ones(R, 1, dtype=marg.dtype)
    for k in range(m):  # one axis (a house's demand) at a time, batched over rows and agents
        w = (w[:, :, None] * marg[:, k, None, :]).reshape(R, -1)
    return w


def expectation(table: np.ndarray, belief: np.ndarray, q: int) -> np.ndarray:
    """[B, n, p]: the expectation of table [n, p, S] (S = (L^D)^q) under each row's and agent's belief
    [B, n, p_all, D, L], the first q houses' per-demand marginals taken as independent."""
    n, p, S = table.shape
    B, _, _, D, L = belief.shape
    axes = q * D
    m2 = (axes + 1) // 2  # the low block: contracted by the batched matrix product
    m1 = axes - m2
    lo_n, hi_n = L**m2, L**m1
    with one_thread():
        Tt = torch.from_numpy(table).reshape(n, p * hi_n, lo_n).transpose(1, 2).contiguous()  # [n, L^m2, p L^m1]
        # a copy: the env's beliefs are read-only
        marg = torch.from_numpy(np.array(belief[:, :, :q], dtype=np.float64)).reshape(B * n, axes, L)
        out = torch.empty(n, B, p, dtype=torch.float64)
        chunk = max(1, min(B, CHUNK_BYTES // (8 * n * (2 * p * hi_n + lo_n + hi_n))))
        for lo in range(0, B, chunk):
            mg = marg[lo * n: (lo + chunk) * n]
            c = len(mg) // n
            low = _outer(mg[:, m1:]).reshape(c, n, lo_n).transpose(0, 1)  # [n, c, L^m2]
            high = _outer(mg[:, :m1]).reshape(c, n, hi_n).transpose(0, 1).contiguous()  # [n, c, L^m1]
            X = torch.bmm(low, Tt).view(n * c, p, hi_n)  # the low axes summed out
            out[:, lo: lo + c] = torch.bmm(X, high.view(n * c, hi_n, 1)).view(n, c, p)  # then the high ones
    return out.permute(1, 0, 2).numpy()


class PlannerValues:
    """callable(state) -> [B, n, p]: each agent's value of each house from its own belief, for one team.
    core.evaluation.evaluate.planner_policy turns it into a Policy (argmax or Eq. 7, the evaluation's
    uniforms)."""

    method = "exact"

    def __init__(self, tables: DeviationTables):
        self.tables = tables
        self.q = tables.solution.problem.dims[0]

    def __call__(self, state: env.EnvState) -> np.ndarray:
        return self.values(state.belief, state.t)

    def values(self, belief: np.ndarray, t: int) -> np.ndarray:
        return expectation(self.tables.at(t), belief, self.q)


class Stacked:
    """K teams' planners over one batch, team k on rows [k N, (k + 1) N) (core.model.env.make_params' order)."""

    def __init__(self, parts: list, rows: int):
        self.parts, self.rows = parts, rows
        self.method = "heuristic" if any(x.method == "heuristic" for x in parts) else "exact"

    def __call__(self, state: env.EnvState) -> np.ndarray:
        return self.values(state.belief, state.t)

    def values(self, belief: np.ndarray, t: int) -> np.ndarray:
        if len(self.parts) == 1:
            return self.parts[0].values(belief, t)
        N = self.rows
        return np.concatenate([x.values(belief[k * N: (k + 1) * N], t) for k, x in enumerate(self.parts)])


_TABLES: dict[tuple, DeviationTables] = {}  # in-process, like the solutions: a study's variants share capabilities
_TABLES_BYTES = 256 * 2**20


def is_cached(params: env.EnvParams) -> bool:
    """Whether this process holds the planner's tables of row 0's team (a replay then reads them at once)."""
    return _key(params) in _TABLES


def tables_for(params: env.EnvParams) -> DeviationTables | None:
    """The planner's tables of the team of row 0 of `params` (cached beside its solution), None beyond the
    exact budget. When the team is not solved yet and its tables are kept whole, they are read from the
    solver's own backups as it solves (core.potential.exact.solve's on_step): one pass instead of two."""
    key = _key(params)
    if key in _TABLES:  # the tables hold their solution: still valid if the solver's cache let it go
        return _TABLES[key]
    pb = Problem(exact.first_row(params))
    fuse = (not exact.is_cached(params) and pb.fits() and table_bytes(pb) <= TABLE_BYTES
            and 8 * len(pb.leaves[1]) * pb.states <= CHUNK_BYTES)
    if fuse:
        whole = np.empty((pb.scenario.horizon, pb.params.n, pb.scenario.houses, pb.states))

        def on_step(t: int, Q: np.ndarray, policy_t: np.ndarray) -> None:
            whole[t] = gather(pb, Q, policy_t, 0.0)  # the bonus needs max |V*|: added once solved

        sol = exact.solved(params, on_step)
        bonus = prefer(sol)
        for t in range(pb.scenario.horizon):
            whole[t] += bonus * _own(pb.joint[sol.policy[t].astype(np.int64)], pb.scenario.houses)
        tab = DeviationTables(sol, whole, bonus)
    else:
        sol = exact.solved(params)
        if sol is None:
            return None
        tab = DeviationTables.build(sol)
    while _TABLES and sum(x.nbytes for x in _TABLES.values()) + tab.nbytes > _TABLES_BYTES:
        _TABLES.pop(next(iter(_TABLES)))
    _TABLES[key] = tab
    return tab


def _key(params: env.EnvParams) -> tuple:
    return params.scenario, params.caps[0].tobytes(), params.aux_active, params.sudden_event


def team_rows(params: env.EnvParams, k: int, N: int) -> env.EnvParams:
    """The params of team k alone (rows [k N, (k + 1) N))."""
    sl = slice(k * N, (k + 1) * N)
    return replace(params, **{f: getattr(params, f)[sl] for f in ("caps", "sensing", "comm", "u", "b_th", "w")})


def planner_values(params: env.EnvParams, teams: int = 1):
    """The planner's values for the env `params` of `teams` stacked teams (equal blocks of rows): exact for a
    team inside the solver's budget, else the look-ahead heuristic from each agent's own belief
    (core.potential.planner_heuristic), labelled so."""
    N = params.batch // teams
    parts = []
    for k in range(teams):
        one = team_rows(params, k, N)
        tab = tables_for(one)
        parts.append(PlannerValues(tab) if tab is not None else BeliefLookahead(one))
    return Stacked(parts, N)
