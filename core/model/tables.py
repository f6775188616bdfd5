"""The model's probability tables, built once from a scenario.

T (transition), O (observation) and I (communication) are dense arrays whose
last axis is a distribution; `Tables.check()` asserts it. The batched
environment and the loop reference both read these same arrays, so the
family's numbers live in exactly one place (documented in docs/model.md).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from core.spec.specs import CAPABILITY_MAX, ScenarioSpec

FIRE, RESCUE = 0, 1
INTACT, CORRUPTED, LOST = 0, 1, 2


@dataclass(frozen=True)
class Tables:
    """All arrays are float64 and indexed as documented.

    fire[k, nb, l, l2]   P(next fire l2 | fire l, joint fire capability k, neighbour burning nb)
    rescue[k, f, l, l2]  P(next rescue l2 | rescue l, joint rescue capability k, fire level f)
    obs[d, s, l, z]      P(observation z of demand d | true level l, sensing s)
    comm[c, o]           P(outcome o in (intact, corrupted, lost) | sender comm c)
    initial[d, l]        P(initial level l) of a regular house
    """

    fire: np.ndarray
    rescue: np.ndarray
    obs: np.ndarray
    comm: np.ndarray
    initial: np.ndarray
    kmax: int

    @property
    def levels(self) -> int:
        return self.fire.shape[-1]

    @property
    def n_obs(self) -> int:
        return self.obs.shape[-1]

    def check(self, atol: float = 1e-12) -> None:
        for name in ("fire", "rescue", "obs", "comm", "initial"):
            a = getattr(self, name)
            if (a < 0).any() or not np.allclose(a.sum(-1), 1.0, atol=atol):
                raise AssertionError(f"table {name} is not a distribution over its last axis")


def capability_effect(q: float, k: np.ndarray, level: np.ndarray, exponent: float) -> np.ndarray:
    """P(one level down) with joint capability k at level l: 1 - (1 - q)^(k / l^exponent).

    Each unit of capability is an independent chance q scaled by how severe the
    level is; so the chance grows with k, shrinks with l (exponent > 0), and the
    worst levels need several agents for a good chance.
    """
    k = np.asarray(k, dtype=float)
    level = np.maximum(np.asarray(level, dtype=float), 1.0)
    return 1.0 - (1.0 - q) ** (k / level**exponent)


def fire_table(s: ScenarioSpec, kmax: int) -> np.ndarray:
    tp, L = s.transition, s.levels
    T = np.zeros((kmax + 1, 2, L, L))
    for k in range(kmax + 1):
        for nb in (0, 1):
            for l in range(L):
                up_l, down_l = min(l + 1, L - 1), max(l - 1, 0)
                if k == 0:
                    p_up = tp.spread_neighbour if nb else (tp.spread_alone if l > 0 else 0.0)
                    T[k, nb, l, up_l] += p_up
                    T[k, nb, l, l] += 1.0 - p_up
                elif tp.extinguish_capability is not None and k >= tp.extinguish_capability:
                    T[k, nb, l, 0] = 1.0
                else:
                    q = tp.effect_neighbour if nb else tp.effect_alone
                    p_down = float(capability_effect(q, k, l, tp.level_exponent)) if l > 0 else 0.0
                    T[k, nb, l, down_l] += p_down
                    T[k, nb, l, l] += 1.0 - p_down
    return T


def rescue_table(s: ScenarioSpec, kmax: int) -> np.ndarray:
    tp, L = s.transition, s.levels
    T = np.zeros((kmax + 1, L, L, L))
    for k in range(kmax + 1):
        for f in range(L):
            hinder = 1.0 - tp.fire_hindrance * f / (L - 1)
            for l in range(L):
                p_down = 0.0
                if k > 0 and l > 0:
                    p_down = float(capability_effect(tp.rescue_effect, k, l, tp.level_exponent)) * hinder
                T[k, f, l, max(l - 1, 0)] += p_down
                T[k, f, l, l] += 1.0 - p_down
    return T


def observation_table(s: ScenarioSpec) -> np.ndarray:
    o = _observation_table(s)
    eps = s.observation.floor
    if eps > 0:  # every outcome keeps at least eps before renormalising (0: the table untouched, bit for bit)
        o = np.maximum(o, eps)
        o /= o.sum(-1, keepdims=True)
    return o


def _observation_table(s: ScenarioSpec) -> np.ndarray:
    L, op = s.levels, s.observation
    S = CAPABILITY_MAX + 1
    if op.model == "flames":
        # MADP FireFighting: Flames (z=1) with 0.2 at level 0, 0.5 at 1, 0.8 at >= 2; sensing plays no part.
        p_flames = np.array([0.2, 0.5] + [0.8] * (L - 2))[:L]
        o = np.stack([1.0 - p_flames, p_flames], axis=-1)
        return np.broadcast_to(o, (1, S, L, 2)).copy()
    o = np.zeros((S, L, L))
    for sens in range(S):
        acc = op.base_accuracy + op.accuracy_slope * sens
        for l in range(L):
            o[sens, l, l] += acc
            wrong = [x for x in (l - 1, l + 1) if 0 <= x < L]
            for x in wrong:
                o[sens, l, x] += (1.0 - acc) / len(wrong)
    return np.broadcast_to(o, (s.demands, S, L, L)).copy()


def comm_table(s: ScenarioSpec) -> np.ndarray:
    cp = s.comm
    c = np.arange(CAPABILITY_MAX + 1)
    rel = cp.base_reliability + cp.reliability_slope * c
    return np.stack([rel, (1 - rel) * cp.corrupt_share, (1 - rel) * (1 - cp.corrupt_share)], axis=-1)


def initial_table(s: ScenarioSpec, heavy: bool | None = None) -> np.ndarray:
    """Initial distribution of a regular house's demand: uniform over all levels,
    or over the top two levels when heavy (>= 3 of 0..4, as in Fig. 6)."""
    L = s.levels
    heavy = (s.initial == "heavy") if heavy is None else heavy
    p = np.zeros(L)
    if heavy:
        p[max(1, L - 2):] = 1.0
    else:
        p[:] = 1.0
    p /= p.sum()
    return np.broadcast_to(p, (s.demands, L)).copy()


def channel_matrix(channel: str, n: int) -> np.ndarray:
    """adj[i, j] = True if receiver i gets sender j's message (never itself)."""
    adj = np.zeros((n, n), dtype=bool)
    if channel == "all":
        adj[:] = True
    elif channel == "ring":
        for i in range(n):
            adj[i, (i - 1) % n] = adj[i, (i + 1) % n] = True
    np.fill_diagonal(adj, False)
    return adj


def build_tables(s: ScenarioSpec, n_agents: int, heavy: bool | None = None) -> Tables:
    kmax = CAPABILITY_MAX * n_agents
    t = Tables(
        fire=fire_table(s, kmax),
        rescue=rescue_table(s, kmax),
        obs=observation_table(s),
        comm=comm_table(s),
        initial=initial_table(s, heavy),
        kmax=kmax,
    )
    t.check()
    return t
