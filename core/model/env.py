"""The batched HT Dec-POMDP environment, in the style of gymnax.

`reset(keys, params)` and `step(state, actions, params)` are pure: all
randomness comes from the per-episode keys in the state (core.model.rng), and both
advance B episodes x n agents x p houses with array operations. Rows of a
batch may belong to different teams (a sweep): every agent parameter is an
array of shape [B, n].

Order of one step (docs/model.md, "Step"): agents are assigned (actions) ->
every house transitions given the joint capability at it -> sudden event ->
each agent observes its house -> messages cross the channel -> beliefs update
(Eq. 2) -> rewards: each agent's belief reward and the system reward.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from functools import cached_property

import numpy as np

from core.model import beliefs as B_
from core.model import rng
from core.model.rewards import belief_reward, belief_reward_lm, system_reward  # noqa: F401 - env.belief_reward as before
from core.model.tables import CORRUPTED, FIRE, INTACT, LOST, RESCUE, Tables, build_tables, channel_matrix
from core.spec.specs import ScenarioSpec, TeamSpec

# Streams of core.model.rng, one per kind of draw.
S_INIT, S_FIRE, S_RESCUE, S_OBS, S_COMM, S_CORRUPT = 1, 2, 3, 4, 5, 6
S_STEP = 0x57E9  # step keys: derive(episode key, S_STEP, t), apart from the initial-state stream


@dataclass(frozen=True)
class EnvParams:
    """Everything that stays fixed during an episode. Agent arrays are [B, n]."""

    scenario: ScenarioSpec
    tables: Tables
    caps: np.ndarray  # [B, n, D] fire (and rescue) capability
    sensing: np.ndarray  # [B, n]
    comm: np.ndarray  # [B, n]
    u: np.ndarray  # [B, n]
    b_th: np.ndarray  # [B, n]
    w: np.ndarray  # [B, n]
    adj: np.ndarray  # [n, n] receiver i hears sender j
    aux: np.ndarray  # [p] bool: auxiliary houses
    aux_active: bool = False  # evaluation: auxiliary houses start at the top level and evolve
    sudden_event: int | None = None
    completion_after: int = 0  # completion only counts from this step (the sudden event)

    @property
    def batch(self) -> int:
        return self.caps.shape[0]

    @cached_property
    def fast(self) -> _Fast:
        """Tables arranged for `step`, derived once from these params (not a field)."""
        return _Fast(self)

    @property
    def n(self) -> int:
        return self.caps.shape[1]


class _Draws:
    """A table of distributions (last axis) ready for inverse-CDF draws by flat row index:
    the very draws rng.categorical makes on those rows, as a few contiguous array operations."""

    def __init__(self, probs: np.ndarray):
        cdf, last = rng.cdf_table(probs)
        self.cdf = np.ascontiguousarray(cdf.reshape(-1, cdf.shape[-1]).T)  # [C-1, rows]
        self.last = np.ascontiguousarray(last.reshape(-1))

    def __call__(self, u: np.ndarray, rows: np.ndarray) -> np.ndarray:
        out = (u >= self.cdf[0].take(rows)).astype(np.int64)
        for c in range(1, len(self.cdf)):
            out += u >= self.cdf[c].take(rows)
        np.minimum(out, self.last.take(rows), out=out)
        return out


class _Fast:
    """Per-params lookup tables and index arrays for `step`, built once per EnvParams."""

    def __init__(self, params: EnvParams):
        t = params.tables
        B, n, p = params.batch, params.n, params.scenario.houses
        D, L, Z = params.scenario.demands, t.levels, t.n_obs
        S, C = t.obs.shape[1], t.comm.shape[0]
        self.fire = _Draws(t.fire)  # rows (k, nb, l)
        self.rescue = _Draws(t.rescue)  # rows (k, f, l)
        self.obs = _Draws(t.obs)  # rows (d, s, l)
        self.obs_base = (((np.arange(D) * S)[None, None, :] + params.sensing[..., None]) * L).reshape(-1)
        house = np.arange(B * p) % p
        self.not_first, self.not_last = house != 0, house != p - 1
        self.row_base = np.arange(B)[:, None] * p
        # Links i <- j by the sender's comm; links the channel does not have are always lost.
        cdf, last = rng.cdf_table(t.comm)
        c = np.broadcast_to(params.comm[:, None, :], (B, n, n))
        adj = np.broadcast_to(params.adj[None], (B, n, n))
        self.comm_cdf = [np.where(adj, cdf[c, m], -1.0).reshape(-1) for m in range(cdf.shape[-1])]
        self.comm_last = np.where(adj, last[c], LOST).reshape(-1)
        self.eye = np.eye(n, dtype=bool)
        self.any_aux = bool(params.aux.any())
        self.b_th = params.b_th.reshape(-1)
        self.w = params.w.reshape(-1)
        # Link likelihoods lik_table[d][l, kind * Z + z]: kind s < S is the own observation with
        # sensing s, S + c S + s a message from a sender with comm c and sensing s, the last 1 (unheard).
        obs_t = t.obs.transpose(1, 0, 3, 2)  # [s, d, z, l]
        rel = t.comm[:, INTACT][:, None, None, None, None]
        cor = t.comm[:, CORRUPTED][:, None, None, None, None]
        msg = B_.message_likelihood(obs_t[None], rel, cor, Z).reshape(C * S, D, Z, L)
        table = np.concatenate([obs_t, msg, np.ones((1, D, Z, L))])  # [kind, d, z, l]
        self.lik_table = np.ascontiguousarray(table.transpose(1, 3, 0, 2).reshape(D, L, -1))
        self.lik_ones = S + C * S
        kind = S + params.comm[:, None, :] * S + params.sensing[:, None, :]  # [B, i, j]: sender j's message
        kind = np.broadcast_to(kind, (B, n, n)).copy()
        kind[:, np.arange(n), np.arange(n)] = params.sensing
        self.lik_kind = kind


@dataclass(frozen=True)
class EnvState:
    levels: np.ndarray  # [B, p, D] int64, the true state
    belief: np.ndarray  # [B, n, p, D, L] float64
    keys: np.ndarray  # [B] uint64 episode keys
    t: int  # steps taken (all episodes in lockstep)
    completion: np.ndarray  # [B] first step with all demands 0 (from completion_after on), -1 if none
    # (belief, the same belief level-major [D, L, p, B*n]) as `step` left it: the form the update
    # computes in, kept so the next step need not convert again. Used only while `belief` is that object.
    belief_lm: tuple | None = field(default=None, compare=False, repr=False)
    # The last step's assignments and which messages arrived (None before the first step): what an
    # agent's network may read besides its belief (observation_vector). `step` itself never reads them.
    actions: np.ndarray | None = field(default=None, compare=False, repr=False)  # [B, n]
    heard: np.ndarray | None = field(default=None, compare=False, repr=False)  # [B, n, n] i <- j arrived
    # [B, i, j] the house of the last header receiver i heard from j, -1 if none yet: kept only when
    # the scenario predicts unheard agents at their last known house (unheard "last_known").
    last_house: np.ndarray | None = field(default=None, compare=False, repr=False)


@dataclass(frozen=True)
class StepInfo:
    system_reward: np.ndarray  # [B]
    belief_reward: np.ndarray  # [B, n]
    obs: np.ndarray  # [B, n, D]
    heard: np.ndarray  # [B, n, n]


def make_params(
    scenario: ScenarioSpec,
    teams: TeamSpec | list[TeamSpec],
    episodes_per_team: int,
    *,
    evaluation: bool = False,
    heavy: bool | None = None,
    auxiliary: bool | None = None,
    sudden_event: int | None = None,
) -> EnvParams:
    """Rows are team-major: rows [k*E, (k+1)*E) are team k's episodes.

    In evaluation, auxiliary houses are active and the scenario's sudden event
    applies (each can be overridden); in training neither is.
    """
    teams = [teams] if isinstance(teams, TeamSpec) else list(teams)
    n = teams[0].n
    if any(t.n != n for t in teams):
        raise ValueError("teams: every team stacked in one batch must have the same number of agents")
    D = scenario.demands

    def arr(attr, dtype=float):
        a = np.array([[getattr(ag, attr) for ag in t.agents] for t in teams], dtype=dtype)
        return np.repeat(a, episodes_per_team, axis=0)

    caps = np.stack([arr("fire", np.int64), arr("rescue", np.int64)], axis=-1)[..., :D]
    aux = np.zeros(scenario.houses, dtype=bool)
    aux[scenario.regular :] = True
    aux_active = evaluation if auxiliary is None else auxiliary
    ev = (scenario.sudden_event if evaluation else None) if sudden_event is None else sudden_event
    return EnvParams(
        scenario=scenario,
        tables=build_tables(scenario, n, heavy),
        caps=caps,
        sensing=arr("sensing", np.int64),
        comm=arr("comm", np.int64),
        u=arr("u"),
        b_th=arr("b_th"),
        w=arr("w"),
        adj=channel_matrix(scenario.comm.channel, n),
        aux=aux,
        aux_active=bool(aux_active) and scenario.auxiliary > 0,
        sudden_event=ev,
        completion_after=ev or 0,
    )


def initial_belief(params: EnvParams) -> np.ndarray:
    """b^0: the scenario's initial distribution for regular houses; auxiliary
    houses are believed at 0 (they were at 0 in training: unforeseen)."""
    t = params.tables
    s = params.scenario
    b = np.broadcast_to(t.initial[None, :, :], (s.houses, s.demands, t.levels)).copy()
    b[params.aux] = 0.0
    b[params.aux, :, 0] = 1.0
    return np.broadcast_to(b, (params.batch, params.n) + b.shape).copy()


def reset(keys: np.ndarray, params: EnvParams) -> EnvState:
    s, t = params.scenario, params.tables
    Bn = params.batch
    keys = np.asarray(keys, dtype=np.uint64)
    if keys.shape != (Bn,):
        raise ValueError(f"keys: expected shape ({Bn},), got {keys.shape}")
    u = rng.uniform(keys, S_INIT, (s.houses, s.demands))
    levels = rng.categorical(u, np.broadcast_to(t.initial, (Bn, s.houses, s.demands, t.levels)))
    levels[:, params.aux, :] = (t.levels - 1) if params.aux_active else 0
    return EnvState(
        levels=levels.astype(np.int64),
        belief=initial_belief(params),
        keys=keys,
        t=0,
        completion=np.full(Bn, -1, dtype=np.int64),
    )


def joint_capability(actions: np.ndarray, caps: np.ndarray, houses: int) -> np.ndarray:
    """[B, p, D]: sum of the assigned agents' capability for each demand."""
    Bn, n = actions.shape
    rows = (np.arange(Bn)[:, None] * houses + actions).reshape(-1)
    k = np.empty((Bn, houses, caps.shape[-1]), dtype=np.int64)
    for d in range(caps.shape[-1]):
        k[..., d] = np.bincount(rows, weights=caps[..., d].reshape(-1), minlength=Bn * houses).reshape(Bn, houses)
    return k


def _burning_neighbour(fire: np.ndarray, f: _Fast) -> np.ndarray:
    """[B * p] bool: a line neighbour of the house burns (fire level > 0); fire is [B * p]."""
    burning = fire > 0
    nb = np.zeros_like(burning)
    np.logical_and(burning[:-1], f.not_first[1:], out=nb[1:])
    nb[:-1] |= burning[1:] & f.not_last[:-1]
    return nb


def transition(levels: np.ndarray, k: np.ndarray, keys: np.ndarray, params: EnvParams,
               u: tuple[np.ndarray, np.ndarray] | None = None) -> np.ndarray:
    """u: this step's fire and rescue uniforms if already drawn (step draws every stream at once)."""
    t, f = params.tables, params.fast
    Bn, p, D = levels.shape
    L = t.levels
    k = np.minimum(k, t.kmax)
    fire = levels[..., FIRE].reshape(-1)
    nb = _burning_neighbour(fire, f)
    new = np.empty_like(levels)
    u_fire, u_rescue = u if u is not None else (rng.uniform(keys, S_FIRE, (p,)), rng.uniform(keys, S_RESCUE, (p,)))
    new[..., FIRE] = f.fire(u_fire.reshape(-1), (k[..., FIRE].reshape(-1) * 2 + nb) * L + fire).reshape(Bn, p)
    if D > 1:
        rows = (k[..., RESCUE].reshape(-1) * L + fire) * L + levels[..., RESCUE].reshape(-1)
        new[..., RESCUE] = f.rescue(u_rescue.reshape(-1), rows).reshape(Bn, p)
    if not params.aux_active and f.any_aux:
        new[:, params.aux, :] = 0
    return new


def observe(levels: np.ndarray, actions: np.ndarray, keys: np.ndarray, params: EnvParams,
            u: np.ndarray | None = None) -> np.ndarray:
    """[B, n, D]: each agent's observation of the house it is at."""
    f = params.fast
    Bn, p, D = levels.shape
    n = actions.shape[1]
    at = np.take(levels.reshape(Bn * p, D), (f.row_base + actions).reshape(-1), axis=0)  # [B*n, D]
    u = rng.uniform(keys, S_OBS, (n, D)) if u is None else u
    return f.obs(u.reshape(-1), f.obs_base + at.reshape(-1)).reshape(Bn, n, D)


def link_outcomes(u: np.ndarray, params: EnvParams) -> np.ndarray:
    """[B * n * n] outcome (INTACT / CORRUPTED / LOST) of each link i <- j from its uniforms [B, n, n]."""
    f = params.fast
    u = np.asarray(u).reshape(-1)
    outcome = (u >= f.comm_cdf[0]).astype(np.int64)
    for c in f.comm_cdf[1:]:
        outcome += u >= c
    np.minimum(outcome, f.comm_last, out=outcome)
    return outcome


def communicate(obs: np.ndarray, keys: np.ndarray, params: EnvParams, u: np.ndarray | None = None):
    """Per link i <- j: outcome (intact / corrupted / lost) by the sender's comm.
    Returns heard [B,i,j] and the observation each receiver got [B,i,j,D]
    (on the diagonal, never a message, the agent's own observation)."""
    t = params.tables
    Bn, n, D = obs.shape
    outcome = link_outcomes(rng.uniform(keys, S_COMM, (n, n)) if u is None else u, params)
    heard_obs = np.broadcast_to(obs[:, None, :, :], (Bn, n, n, D)).copy()
    corrupted = np.flatnonzero(outcome == CORRUPTED)  # a corrupted report is a uniformly random observation
    if corrupted.size:
        rows, link = np.divmod(corrupted, n * n)
        u = rng.uniform_at(keys, S_CORRUPT, rows[:, None], link[:, None] * D + np.arange(D))
        heard_obs.reshape(-1, D)[corrupted] = np.floor(u * t.n_obs).astype(np.int64)
    return (outcome != LOST).reshape(Bn, n, n), heard_obs


def step_keys(state: EnvState) -> np.ndarray:
    """The keys of the step about to be taken: derive(episode key, S_STEP, t + 1)."""
    return rng.derive(state.keys, S_STEP, state.t + 1)


def step(state: EnvState, actions: np.ndarray, params: EnvParams) -> tuple[EnvState, StepInfo]:
    s, t, f = params.scenario, params.tables, params.fast
    actions = np.asarray(actions, dtype=np.int64)
    if actions.shape != (params.batch, params.n) or actions.min() < 0 or actions.max() >= s.houses:
        raise ValueError(f"actions: expected shape ({params.batch}, {params.n}) with houses in 0..{s.houses - 1}")
    Bn, n, p, D = params.batch, params.n, s.houses, s.demands
    keys = step_keys(state)
    k = joint_capability(actions, params.caps, p)
    u_fire, u_rescue, u_obs, u_comm = rng.uniforms(keys, [(S_FIRE, (p,)), (S_RESCUE, (p,)), (S_OBS, (n, D)),
                                                          (S_COMM, (n, n))])
    levels = transition(state.levels, k, keys, params, (u_fire, u_rescue))
    t_next = state.t + 1
    if params.sudden_event is not None and t_next == params.sudden_event:
        levels[..., FIRE] = t.levels - 1
        if not params.aux_active:
            levels[:, params.aux, :] = 0
    obs = observe(levels, actions, keys, params, u_obs)
    heard, heard_obs = communicate(obs, keys, params, u_comm)
    known = heard | f.eye
    # What each link's report says about the levels, gathered from the precomputed likelihood
    # table: the own observation, a message by its sender's comm and sensing, or 1 if unheard.
    kind = np.where(known, f.lik_kind, f.lik_ones)  # [B, i, j]
    col = (kind[..., None] * t.n_obs + heard_obs).reshape(-1, D)  # [link pair, d]

    def lik(pairs: np.ndarray) -> np.ndarray:
        out = np.empty((D, t.levels, len(pairs)))
        for d in range(D):
            np.take(f.lik_table[d], col[pairs, d], axis=1, out=out[d])
        return out

    lik.table, lik.col = f.lik_table, col  # the compiled belief update (core/model/kernels.py) reads these directly

    cached = state.belief_lm
    lm = cached[1] if cached is not None and cached[0] is state.belief else B_.to_lm(state.belief)
    last = None
    opts = {}
    if s.unheard != "absent" or s.u_form != "additive" or s.u_scope != "all":
        opts = dict(u_form=s.u_form, u_scope=s.u_scope, unheard=s.unheard)
        if s.unheard == "last_known":
            last = state.last_house if state.last_house is not None else np.full((Bn, n, n), -1, dtype=np.int64)
            opts["assumed"] = last
            last = np.where(heard, actions[:, None, :], last)
    post = B_.update_lm(lm, actions, params.caps, params.u, known, lik, t, params.aux, **opts)
    belief = B_.from_lm(post, (Bn, n))
    belief.setflags(write=False)  # the level-major copy must stay the same belief
    b_reward = belief_reward_lm(post, f.b_th, f.w, s.credit).reshape(Bn, n)  # Eq. 6, as belief_reward()
    all_zero = (levels == 0).reshape(Bn, -1).all(-1)
    newly = all_zero & (state.completion < 0) & (t_next >= params.completion_after)
    completion = np.where(newly, t_next, state.completion)
    info = StepInfo(system_reward=system_reward(levels, s), belief_reward=b_reward, obs=obs, heard=heard)
    new_state = replace(state, levels=levels, belief=belief, t=t_next, completion=completion, belief_lm=(belief, post),
                        actions=actions, heard=heard, last_house=last)
    return new_state, info
