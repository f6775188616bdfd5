"""The batched HT Dec-POMDP environment, in the style of gymnax.

`reset(keys, params)` and `step(state, actions, params)` are pure: all
randomness comes from the per-episode keys in the state (core.rng), and both
advance B episodes x n agents x p houses with array operations. Rows of a
batch may belong to different teams (a sweep): every agent parameter is an
array of shape [B, n].

Order of one step (docs/model.md, "Step"): agents are assigned (actions) ->
every house transitions given the joint capability at it -> sudden event ->
each agent observes its house -> messages cross the channel -> beliefs update
(Eq. 2) -> rewards: each agent's belief reward and the system reward.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from . import beliefs as B_
from . import rng
from .specs import ScenarioSpec, TeamSpec
from .tables import CORRUPTED, FIRE, INTACT, LOST, RESCUE, Tables, build_tables, channel_matrix

# Streams of core.rng, one per kind of draw.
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

    @property
    def n(self) -> int:
        return self.caps.shape[1]


@dataclass(frozen=True)
class EnvState:
    levels: np.ndarray  # [B, p, D] int64, the true state
    belief: np.ndarray  # [B, n, p, D, L] float64
    keys: np.ndarray  # [B] uint64 episode keys
    t: int  # steps taken (all episodes in lockstep)
    completion: np.ndarray  # [B] first step with all demands 0 (from completion_after on), -1 if none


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
    onehot = (actions[..., None] == np.arange(houses)).astype(np.int64)  # [B, n, p]
    return np.einsum("bnp,bnd->bpd", onehot, caps)


def transition(levels: np.ndarray, k: np.ndarray, keys: np.ndarray, params: EnvParams) -> np.ndarray:
    t = params.tables
    k = np.minimum(k, t.kmax)
    fire = levels[..., FIRE]
    nb = (B_.neighbour_burning_prob((fire == 0).astype(float)) > 0.5).astype(np.int64)
    probs = t.fire[k[..., FIRE], nb, fire]  # [B, p, L]
    new = np.empty_like(levels)
    new[..., FIRE] = rng.categorical(rng.uniform(keys, S_FIRE, fire.shape[1:]), probs)
    if levels.shape[-1] > 1:
        probs_r = t.rescue[k[..., RESCUE], fire, levels[..., RESCUE]]
        new[..., RESCUE] = rng.categorical(rng.uniform(keys, S_RESCUE, fire.shape[1:]), probs_r)
    if not params.aux_active:
        new[:, params.aux, :] = 0
    return new


def observe(levels: np.ndarray, actions: np.ndarray, keys: np.ndarray, params: EnvParams) -> np.ndarray:
    """[B, n, D]: each agent's observation of the house it is at."""
    t = params.tables
    D = levels.shape[-1]
    at = np.take_along_axis(levels, actions[..., None], axis=1)  # [B, n, D]
    sens = np.broadcast_to(params.sensing[..., None], at.shape)
    probs = t.obs[np.arange(D), sens, at]  # [B, n, D, Z]
    return rng.categorical(rng.uniform(keys, S_OBS, at.shape[1:]), probs)


def communicate(obs: np.ndarray, keys: np.ndarray, params: EnvParams):
    """Per link i <- j: outcome (intact / corrupted / lost) by the sender's comm.
    Returns heard [B,i,j] and the observation each receiver got [B,i,j,D]."""
    t = params.tables
    Bn, n, D = obs.shape
    probs = np.broadcast_to(t.comm[params.comm][:, None, :, :], (Bn, n, n, 3))
    outcome = rng.categorical(rng.uniform(keys, S_COMM, (n, n)), probs)
    outcome = np.where(params.adj[None], outcome, LOST)
    random_z = np.floor(rng.uniform(keys, S_CORRUPT, (n, n, D)) * t.n_obs).astype(np.int64)
    heard_obs = np.where((outcome == CORRUPTED)[..., None], random_z, obs[:, None, :, :])
    return outcome != LOST, heard_obs


def belief_reward(belief: np.ndarray, b_th: np.ndarray, w: np.ndarray) -> np.ndarray:
    """Eq. 6, f_R(b) = W_l^T R_l: completion level l = number of tasks the agent is
    at least b_th sure are at 0; R_l = w l / P below full completion, R_P = 1."""
    done = belief[..., 0] >= b_th[..., None, None]  # [B, n, p, D]
    frac = done.reshape(done.shape[:2] + (-1,)).mean(-1)
    return np.where(frac >= 1.0, 1.0, w * frac)


def system_reward(levels: np.ndarray, scenario: ScenarioSpec) -> np.ndarray:
    """The same reward on the true state (b_th is moot), or MADP's -sum of fire levels."""
    if scenario.system_reward == "negative_fire":
        return -levels[..., FIRE].sum(-1).astype(float)
    frac = (levels == 0).reshape(levels.shape[0], -1).mean(-1)
    return np.where(frac >= 1.0, 1.0, scenario.system_w * frac)


def step_keys(state: EnvState) -> np.ndarray:
    """The keys of the step about to be taken: derive(episode key, S_STEP, t + 1)."""
    return rng.derive(state.keys, S_STEP, state.t + 1)


def step(state: EnvState, actions: np.ndarray, params: EnvParams) -> tuple[EnvState, StepInfo]:
    s, t = params.scenario, params.tables
    actions = np.asarray(actions, dtype=np.int64)
    if actions.shape != (params.batch, params.n) or actions.min() < 0 or actions.max() >= s.houses:
        raise ValueError(f"actions: expected shape ({params.batch}, {params.n}) with houses in 0..{s.houses - 1}")
    keys = step_keys(state)
    k = joint_capability(actions, params.caps, s.houses)
    levels = transition(state.levels, k, keys, params)
    t_next = state.t + 1
    if params.sudden_event is not None and t_next == params.sudden_event:
        levels[..., FIRE] = t.levels - 1
        if not params.aux_active:
            levels[:, params.aux, :] = 0
    obs = observe(levels, actions, keys, params)
    heard, heard_obs = communicate(obs, keys, params)
    probs = t.comm[params.comm]  # [B, n, 3]
    belief = B_.update(
        state.belief, actions, params.caps, params.sensing, params.u, obs, heard, heard_obs,
        probs[..., INTACT], probs[..., CORRUPTED], t, params.aux,
    )
    all_zero = (levels == 0).reshape(levels.shape[0], -1).all(-1)
    newly = all_zero & (state.completion < 0) & (t_next >= params.completion_after)
    completion = np.where(newly, t_next, state.completion)
    info = StepInfo(
        system_reward=system_reward(levels, s),
        belief_reward=belief_reward(belief, params.b_th, params.w),
        obs=obs,
        heard=heard,
    )
    return replace(state, levels=levels, belief=belief, t=t_next, completion=completion), info


def observation_vector(belief: np.ndarray) -> np.ndarray:
    """The Q-network input: the agent's belief, flattened per agent -> [B, n, p*D*L]."""
    return belief.reshape(belief.shape[:2] + (-1,))
