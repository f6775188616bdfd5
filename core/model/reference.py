"""A loop-based reference of the HT Dec-POMDP model: one episode, one agent at a time.

This module restates the model of docs/model.md in the plainest form: explicit
loops over houses, demands, levels and senders, read straight from the math.
It shares only the probability tables (core.model.tables) with the batched code in
core.model.env / core.model.beliefs and never calls that code, so tests can hold the two
to each other: identical belief updates for identical inputs, and the same
distributions of transitions, observations and messages.

It draws its randomness from one `numpy.random.Generator`, so its trajectories
are not the batched env's (which uses counter-based keys); only distributions
are comparable.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from core.model.belief_predict import uniform_prior
from core.model.tables import CORRUPTED, FIRE, INTACT, LOST, RESCUE, Tables, build_tables, channel_matrix
from core.spec.specs import ScenarioSpec, TeamSpec

TINY = 1e-300  # below this a normaliser counts as zero (same constant as core.model.beliefs)


@dataclass(frozen=True)
class Message:
    """What one sender's message delivers to one receiver.

    The header (sender, house, capabilities, sensing, comm) always survives;
    `obs` is the observation it carried, possibly replaced by a random one.
    """

    sender: int
    house: int
    caps: tuple[int, ...]  # fire (and rescue) capability of the sender, one per demand
    sensing: int
    comm: int
    obs: tuple[int, ...]  # one observation per demand


# ---------------------------------------------------------------- the model's functions

def neighbours(house: int, houses: int) -> list[int]:
    return [h for h in (house - 1, house + 1) if 0 <= h < houses]


def joint_capability_at(house: int, demand: int, actions, caps) -> int:
    """Sum of the capability for `demand` of every agent assigned to `house`."""
    k = 0
    for i, a in enumerate(actions):
        if a == house:
            k += int(caps[i][demand])
    return k


def reference_transition_probs(levels, actions, caps, tables: Tables, scenario: ScenarioSpec,
                               aux_active: bool = False) -> np.ndarray:
    """P(next level) per house and demand, [p, D, L], given the current true levels [p, D],
    the actions [n] (a house each) and the capabilities [n, D].

    Fire: row of T_fire for (joint fire capability, any neighbour burning, level).
    Rescue: row of T_rescue for (joint rescue capability, the house's current fire level, level).
    Auxiliary houses outside evaluation stay at 0.
    """
    p, D = scenario.houses, scenario.demands
    L = tables.levels
    out = np.zeros((p, D, L))
    for h in range(p):
        if h >= scenario.regular and not aux_active:
            out[h, :, 0] = 1.0
            continue
        fire_level = int(levels[h][FIRE])
        burning = False
        for g in neighbours(h, p):
            if levels[g][FIRE] > 0:
                burning = True
        k = min(joint_capability_at(h, FIRE, actions, caps), tables.kmax)
        for l2 in range(L):
            out[h, FIRE, l2] = tables.fire[k, int(burning), fire_level, l2]
        if D > 1:
            k = min(joint_capability_at(h, RESCUE, actions, caps), tables.kmax)
            rescue_level = int(levels[h][RESCUE])
            for l2 in range(L):
                out[h, RESCUE, l2] = tables.rescue[k, fire_level, rescue_level, l2]
    return out


def reference_observation_probs(house_levels, sensing: int, tables: Tables) -> np.ndarray:
    """P(observation z) per demand, [D, Z], of an agent with `sensing` at a house with these levels."""
    D = len(house_levels)
    out = np.zeros((D, tables.n_obs))
    for d in range(D):
        for z in range(tables.n_obs):
            out[d, z] = tables.obs[d, sensing, int(house_levels[d]), z]
    return out


def reference_message_probs(comm: int, tables: Tables) -> dict[str, float]:
    """P(intact), P(corrupted), P(lost) of one message from a sender with `comm`."""
    return {
        "intact": float(tables.comm[comm, INTACT]),
        "corrupted": float(tables.comm[comm, CORRUPTED]),
        "lost": float(tables.comm[comm, LOST]),
    }


def reference_belief_update(belief, own_house: int, own_caps, own_sensing: int, u: float, own_obs,
                            messages: list[Message], tables: Tables, inert=None, *, u_form: str = "additive",
                            u_scope: str = "all", assumed: list[tuple[int, tuple[int, ...]]] = ()) -> np.ndarray:
    """One agent's Eq. 2 update of its factored belief [p, D, L] (docs/model.md, "Belief").

    1. Predict each house and demand with T under the capability the agent knows
       is there: its own, plus that of every sender it heard from (the message
       header names the sender's house and capabilities). Senders it did not hear
       from are counted absent. Fire uses P(a neighbour burns) = 1 - prod over
       neighbours of b(neighbour fire = 0); rescue uses the house's fire belief.
       Inert (auxiliary) houses are predicted unchanged. `assumed` lists (house, caps) of senders
       not heard this step, at the house of their last header (unheard "last_known"): counted in
       the prediction like heard ones, with no evidence.
    2. Add the uniform prior (belief_predict.uniform_prior, the one formula) to every house, or
       (u_scope "news") only to the houses with news: the own house and those of heard senders.
    3. Weigh by the evidence about each house: O(own z | l) for the agent's own
       house, and for every heard sender at the house
       P(intact) O(z | l) + P(corrupted) / Z (a corrupted observation is uniform).
    4. Normalise; if the evidence rules out everything predicted possible, take
       the normalised likelihood; if the evidence contradicts itself, keep the
       prediction.
    """
    p, D, L = np.shape(belief)
    b = np.asarray(belief, dtype=float).tolist()  # plain lists: element access stays cheap in the loops
    if inert is None:
        inert = [False] * p
    Z = tables.n_obs
    present = [(own_house, own_caps)] + [(m.house, m.caps) for m in messages] + list(assumed)
    news = {own_house} | {m.house for m in messages}
    new = np.zeros((p, D, L))
    for h in range(p):
        # 1. predict
        if inert[h]:
            bbar = [list(b[h][d]) for d in range(D)]
        else:
            bbar = [[0.0] * L for _ in range(D)]
            k = [0] * D
            for house, caps in present:
                if house == h:
                    for d in range(D):
                        k[d] += int(caps[d])
            k = [min(x, tables.kmax) for x in k]
            p_all_out = 1.0
            for g in neighbours(h, p):
                p_all_out *= b[g][FIRE][0]
            p_nb = 1.0 - p_all_out
            T_fire = tables.fire[k[FIRE]].tolist()  # [neighbour burning][l][l2]
            for l in range(L):
                for l2 in range(L):
                    t = p_nb * T_fire[1][l][l2] + (1.0 - p_nb) * T_fire[0][l][l2]
                    bbar[FIRE][l2] += b[h][FIRE][l] * t
            if D > 1:
                T_rescue = tables.rescue[k[RESCUE]].tolist()  # [fire level][l][l2]
                for l in range(L):
                    for l2 in range(L):
                        t = 0.0
                        for f in range(L):
                            t += b[h][FIRE][f] * T_rescue[f][l][l2]
                        bbar[RESCUE][l2] += b[h][RESCUE][l] * t
        for d in range(D):
            # 2. uniform prior
            if u_scope == "all" or h in news:
                prior = [float(uniform_prior(bbar[d][l], u, L, u_form == "mixture")) for l in range(L)]
            else:
                prior = list(bbar[d])
            # 3. evidence
            lik = [1.0] * L
            for l in range(L):
                if own_house == h:
                    lik[l] *= float(tables.obs[d, own_sensing, l, int(own_obs[d])])
                for m in messages:
                    if m.house == h:
                        rel, cor = float(tables.comm[m.comm, INTACT]), float(tables.comm[m.comm, CORRUPTED])
                        lik[l] *= rel * float(tables.obs[d, m.sensing, l, int(m.obs[d])]) + cor / Z
            # 4. normalise
            post = [prior[l] * lik[l] for l in range(L)]
            total, total_lik = sum(post), sum(lik)
            for l in range(L):
                if total > TINY:
                    new[h, d, l] = post[l] / total
                elif total_lik > TINY:
                    new[h, d, l] = lik[l] / total_lik
                else:
                    new[h, d, l] = prior[l]
    return new


def reference_task_credit(probs, b_th: float, credit: str = "linear") -> float:
    """What one task earns under Eq. 6: linear, 1 if P(level 0) >= b_th else 0; per_level,
    1 - l / (L - 1) with l the lowest level whose cumulative probability reaches b_th."""
    L = len(probs)
    if credit == "per_level":
        acc, level = 0.0, L - 1
        for l in range(L):
            acc += probs[l]
            if acc >= b_th:
                level = l
                break
        return 1.0 - level / (L - 1)
    return 1.0 if probs[0] >= b_th else 0.0


def reference_belief_reward(belief, b_th: float, w: float, credit: str = "linear") -> float:
    """Eq. 6: 1 if the agent is at least b_th sure every task is at 0, else w * the mean credit per task."""
    p, D, _ = np.shape(belief)
    earned, done = 0.0, 0
    for h in range(p):
        for d in range(D):
            earned += reference_task_credit(belief[h][d], b_th, credit)
            if belief[h][d][0] >= b_th:
                done += 1
    if done == p * D:
        return 1.0
    return w * earned / (p * D)


def reference_system_reward(levels, scenario: ScenarioSpec) -> float:
    """1 when every demand is 0, else system_w * the mean credit per task; or MADP's -sum of fire levels."""
    p, D = np.shape(levels)
    if scenario.system_reward == "negative_fire":
        return -float(sum(int(levels[h][FIRE]) for h in range(p)))
    L = scenario.levels
    done = sum(1 for h in range(p) for d in range(D) if levels[h][d] == 0)
    if done == p * D:
        return 1.0
    if scenario.credit == "per_level":
        return scenario.system_w * sum(1.0 - int(levels[h][d]) / (L - 1) for h in range(p) for d in range(D)) / (p * D)
    return scenario.system_w * done / (p * D)


def reference_initial_belief(scenario: ScenarioSpec, tables: Tables) -> np.ndarray:
    """b^0 of one agent: the initial distribution for regular houses, delta(0) for auxiliary ones."""
    p, D, L = scenario.houses, scenario.demands, tables.levels
    b = np.zeros((p, D, L))
    for h in range(p):
        for d in range(D):
            if h >= scenario.regular:
                b[h, d, 0] = 1.0
            else:
                for l in range(L):
                    b[h, d, l] = tables.initial[d, l]
    return b


# ---------------------------------------------------------------- one episode

@dataclass
class ReferenceStep:
    levels: np.ndarray  # [p, D] true levels after the step
    obs: np.ndarray  # [n, D] own observations
    heard: np.ndarray  # [n, n] receiver i got sender j's message
    heard_obs: np.ndarray  # [n, n, D] observation carried by the message j -> i
    beliefs: np.ndarray  # [n, p, D, L]
    belief_rewards: np.ndarray  # [n]
    system_reward: float


class ReferenceEnv:
    """One episode of the model, in the step order of core.model.env:

    agents are assigned -> every house transitions -> sudden event -> each agent
    observes its house -> messages cross the channel -> beliefs update -> rewards.
    """

    def __init__(self, scenario: ScenarioSpec, team: TeamSpec, *, evaluation: bool = False,
                 heavy: bool | None = None, auxiliary: bool | None = None, sudden_event: int | None = None):
        self.scenario = scenario.validate()
        self.team = team.validate()
        self.n = self.team.n
        self.D = self.scenario.demands
        self.tables = build_tables(self.scenario, self.n, heavy)
        self.caps = [tuple((a.fire, a.rescue)[: self.D]) for a in self.team.agents]
        self.adj = channel_matrix(self.scenario.comm.channel, self.n)
        self.inert = [h >= self.scenario.regular for h in range(self.scenario.houses)]
        self.aux_active = (evaluation if auxiliary is None else bool(auxiliary)) and self.scenario.auxiliary > 0
        if sudden_event is None:
            sudden_event = self.scenario.sudden_event if evaluation else None
        self.sudden_event = sudden_event
        self.completion_after = sudden_event or 0
        self.rng = np.random.default_rng(0)
        self.levels = np.zeros((self.scenario.houses, self.D), dtype=np.int64)
        self.beliefs = np.zeros((self.n, self.scenario.houses, self.D, self.tables.levels))
        self.t = 0
        self.completion = -1
        self.last_house = [[-1] * self.n for _ in range(self.n)]

    def _draw(self, probs) -> int:
        """An index of `probs` drawn with those probabilities (never one of probability 0)."""
        x = self.rng.random() * float(sum(probs))
        acc, last = 0.0, 0
        for i, p in enumerate(probs):
            if p > 0:
                acc += p
                last = i
                if x < acc:
                    return i
        return last

    def reset(self, seed: int | None = None) -> np.ndarray:
        s, tb = self.scenario, self.tables
        self.rng = np.random.default_rng(seed)
        L = tb.levels
        for h in range(s.houses):
            for d in range(self.D):
                if h >= s.regular:
                    self.levels[h, d] = (L - 1) if self.aux_active else 0
                else:
                    self.levels[h, d] = self._draw(tb.initial[d])
        b0 = reference_initial_belief(s, tb)
        self.beliefs = np.stack([b0.copy() for _ in range(self.n)])
        self.t = 0
        self.completion = -1
        self.last_house = [[-1] * self.n for _ in range(self.n)]  # [i][j] house of j's last header i heard
        return self.beliefs.copy()

    def step(self, actions) -> ReferenceStep:
        s, tb = self.scenario, self.tables
        p, D, L, n = s.houses, self.D, tb.levels, self.n
        actions = [int(a) for a in actions]
        if len(actions) != n or min(actions) < 0 or max(actions) >= p:
            raise ValueError(f"actions: expected {n} houses in 0..{p - 1}")
        # transition
        probs = reference_transition_probs(self.levels, actions, self.caps, tb, s, self.aux_active)
        levels = np.zeros_like(self.levels)
        for h in range(p):
            for d in range(D):
                levels[h, d] = self._draw(probs[h, d])
        self.t += 1
        # sudden event
        if self.sudden_event is not None and self.t == self.sudden_event:
            for h in range(p):
                if h < s.regular or self.aux_active:
                    levels[h, FIRE] = L - 1
        self.levels = levels
        # observations
        obs = np.zeros((n, D), dtype=np.int64)
        for i in range(n):
            agent = self.team.agents[i]
            o = reference_observation_probs(levels[actions[i]], agent.sensing, tb)
            for d in range(D):
                obs[i, d] = self._draw(o[d])
        # messages
        heard = np.zeros((n, n), dtype=bool)
        heard_obs = np.zeros((n, n, D), dtype=np.int64)
        inbox: list[list[Message]] = [[] for _ in range(n)]
        for i in range(n):
            for j in range(n):
                if not self.adj[i, j]:
                    continue
                sender = self.team.agents[j]
                outcome = self._draw(tb.comm[sender.comm])
                if outcome == LOST:
                    continue
                carried = tuple(int(x) for x in obs[j])
                if outcome == CORRUPTED:
                    carried = tuple(int(self.rng.integers(tb.n_obs)) for _ in range(D))
                heard[i, j] = True
                heard_obs[i, j] = carried
                inbox[i].append(Message(j, actions[j], self.caps[j], sender.sensing, sender.comm, carried))
        # beliefs
        new = np.zeros_like(self.beliefs)
        for i in range(n):
            agent = self.team.agents[i]
            assumed = []
            if s.unheard == "last_known":  # unheard senders at the house of their last header
                assumed = [(self.last_house[i][j], self.caps[j]) for j in range(n)
                           if j != i and not heard[i, j] and self.last_house[i][j] >= 0]
            new[i] = reference_belief_update(self.beliefs[i], actions[i], self.caps[i], agent.sensing, agent.u,
                                             obs[i], inbox[i], tb, self.inert, u_form=s.u_form, u_scope=s.u_scope,
                                             assumed=assumed)
        for i in range(n):
            for j in range(n):
                if heard[i, j]:
                    self.last_house[i][j] = actions[j]
        self.beliefs = new
        # rewards
        rewards = np.array([reference_belief_reward(new[i], a.b_th, a.w, s.credit)
                            for i, a in enumerate(self.team.agents)])
        if self.completion < 0 and self.t >= self.completion_after and (levels == 0).all():
            self.completion = self.t
        return ReferenceStep(levels.copy(), obs, heard, heard_obs, new.copy(), rewards,
                             reference_system_reward(levels, s))
