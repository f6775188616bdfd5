"""Decentralised deep Q-learning on beliefs (Algorithm 1), batched over agents and teams.

Reads top to bottom like CleanRL's dqn.py: a config dataclass, then `Trainer`
whose `run_round()` is Algorithm 1's episode loop for E parallel episodes of
each of K stacked runs (teams x seeds). Every agent has its own Q-network,
target network, replay memory and Adam state; they are stored stacked
(core.qnet) but never mix: an agent's update reads only its own memory.

Randomness is counter-based (core.rng), keyed by each run's seed: a run gets
identical draws whether it is trained alone or stacked with others, and a run
resumed from a checkpoint continues exactly as if it had never stopped.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import torch

from . import env, rng
from .policies import decide, epsilon_greedy
from .qnet import StackedMLP
from .specs import (
    ScenarioSpec,
    SpecError,
    TeamSpec,
    _float,
    _from_dict,
    _int,
    scenario_from_dict,
    team_from_dict,
    to_dict,
)

REWARDS = ("belief", "system")
S_ACT, S_REPLAY = 7001, 7002


@dataclass(frozen=True)
class LearnerParams:
    hidden: tuple[int, ...] = (64, 64)
    lr: float = 3e-4
    batch_size: int = 64
    buffer_size: int = 20_000  # transitions per agent
    learning_starts: int = 1_000  # transitions per agent before the first update
    train_every: int = 1  # environment steps per gradient update
    target_every: int = 100  # gradient updates between target-network copies
    eps_start: float = 1.0
    eps_end: float = 0.05
    eps_fraction: float = 0.5  # share of the episodes over which epsilon anneals linearly
    num_envs: int = 8  # parallel episodes per run
    gamma: float | None = None  # None: the scenario's discount, capped at 0.99

    def validate(self, prefix: str = "learner") -> LearnerParams:
        hidden = self.hidden
        if not isinstance(hidden, list | tuple) or not 1 <= len(hidden) <= 4:
            raise SpecError(f"{prefix}.hidden", "must list 1..4 layer sizes")
        hidden = tuple(_int(f"{prefix}.hidden[{i}]", h, 1, 1024) for i, h in enumerate(hidden))
        return LearnerParams(
            hidden=hidden,
            lr=_float(f"{prefix}.lr", self.lr, 0.0, 1.0, lo_open=True),
            batch_size=_int(f"{prefix}.batch_size", self.batch_size, 1, 4096),
            buffer_size=_int(f"{prefix}.buffer_size", self.buffer_size, 1, 1_000_000),
            learning_starts=_int(f"{prefix}.learning_starts", self.learning_starts, 0, 1_000_000),
            train_every=_int(f"{prefix}.train_every", self.train_every, 1, 1000),
            target_every=_int(f"{prefix}.target_every", self.target_every, 1, 1_000_000),
            eps_start=_float(f"{prefix}.eps_start", self.eps_start, 0.0, 1.0),
            eps_end=_float(f"{prefix}.eps_end", self.eps_end, 0.0, 1.0),
            eps_fraction=_float(f"{prefix}.eps_fraction", self.eps_fraction, 0.0, 1.0),
            num_envs=_int(f"{prefix}.num_envs", self.num_envs, 1, 1024),
            gamma=None if self.gamma is None else _float(f"{prefix}.gamma", self.gamma, 0.0, 1.0),
        )

    def discount(self, scenario: ScenarioSpec) -> float:
        # The belief carries no clock, so an undiscounted target would never settle.
        return min(scenario.discount, 0.99) if self.gamma is None else self.gamma


@dataclass(frozen=True)
class TrainConfig:
    scenario: ScenarioSpec
    team: TeamSpec
    episodes: int = 500
    seed: int = 0
    reward: str = "belief"  # training reward: each agent's belief reward, or the system reward
    learner: LearnerParams = field(default_factory=LearnerParams)
    preset: str = ""

    def validate(self, prefix: str = "config") -> TrainConfig:
        sc = self.scenario if isinstance(self.scenario, ScenarioSpec) else scenario_from_dict(
            self.scenario, f"{prefix}.scenario")
        tm = self.team if isinstance(self.team, TeamSpec) else team_from_dict(self.team, f"{prefix}.team")
        lp = self.learner if isinstance(self.learner, LearnerParams) else _from_dict(
            LearnerParams, self.learner, f"{prefix}.learner")
        if self.reward not in REWARDS:
            raise SpecError(f"{prefix}.reward", f"must be one of {', '.join(REWARDS)}, got {self.reward!r}")
        return TrainConfig(
            scenario=sc.validate(f"{prefix}.scenario"),
            team=tm.validate(f"{prefix}.team"),
            episodes=_int(f"{prefix}.episodes", self.episodes, 1, 1_000_000),
            seed=_int(f"{prefix}.seed", self.seed, 0, 2**63 - 1),
            reward=self.reward,
            learner=lp.validate(f"{prefix}.learner"),
            preset=str(self.preset),
        )

    @property
    def rounds(self) -> int:
        return math.ceil(self.episodes / self.learner.num_envs)

    def to_dict(self) -> dict:
        return to_dict(self)


def config_from_dict(data: Any, prefix: str = "config") -> TrainConfig:
    return _from_dict(TrainConfig, data, prefix).validate(prefix)


def stack_key(c: TrainConfig) -> tuple:
    """Runs can share one Trainer when everything but seed, team values and reward agrees."""
    return (c.scenario, c.team.n, c.learner, c.rounds)


def epsilon_at(lp: LearnerParams, episode: int, episodes: int) -> float:
    span = max(1.0, lp.eps_fraction * episodes)
    frac = min(1.0, episode / span)
    return lp.eps_start + frac * (lp.eps_end - lp.eps_start)


def discounted(rewards: np.ndarray, gamma: float) -> np.ndarray:
    """Sum over the last axis of gamma^t r_t."""
    return (rewards * gamma ** np.arange(rewards.shape[-1])).sum(-1)


# Layout: the env batch is run-major [B = K*E, n, ...]; the networks are [G = K*n, E, ...].
def to_groups(x: np.ndarray, K: int, n: int) -> np.ndarray:
    E = x.shape[0] // K
    return x.reshape((K, E, n) + x.shape[2:]).swapaxes(1, 2).reshape((K * n, E) + x.shape[2:])


def from_groups(x: np.ndarray, K: int, n: int) -> np.ndarray:
    E = x.shape[1]
    return x.reshape((K, n, E) + x.shape[2:]).swapaxes(1, 2).reshape((K * E, n) + x.shape[2:])


def grouped_inputs(belief: np.ndarray, K: int, n: int) -> torch.Tensor:
    """[G = K*n, E, p*D*L] float32 network inputs: every agent's own belief, grouped by network,
    in one copy (the layout change and the float32 conversion together)."""
    B = belief.shape[0]
    E = B // K
    x = belief.reshape(K, E, n, -1).transpose(0, 2, 1, 3)
    out = np.empty(x.shape, dtype=np.float32)
    np.copyto(out, x, casting="same_kind")
    return torch.from_numpy(out.reshape(K * n, E, -1))


def q_values(net: StackedMLP, belief: np.ndarray, K: int, n: int, inputs: torch.Tensor | None = None) -> np.ndarray:
    """[B, n, p] Q-values of every agent's own network on its own belief."""
    x = grouped_inputs(belief, K, n) if inputs is None else inputs
    with torch.no_grad():
        q = net(x)
    return from_groups(q.numpy(), K, n)


class Trainer:
    """K runs stacked: rows of the env batch are run-major (run k owns rows k*E..k*E+E-1)."""

    def __init__(self, configs: list[TrainConfig]):
        if not configs:
            raise ValueError("configs: need at least one run")
        configs = [c.validate() for c in configs]
        if len({stack_key(c) for c in configs}) != 1:
            raise ValueError("configs: stacked runs must share scenario, team size, learner params and episodes")
        self.configs = configs
        c0 = configs[0]
        self.scenario, self.lp = c0.scenario, c0.learner
        self.K, self.n, self.E = len(configs), c0.team.n, c0.learner.num_envs
        self.G = self.K * self.n
        self.params = env.make_params(self.scenario, [c.team for c in configs], self.E)
        self.gamma = self.lp.discount(self.scenario)
        self.p = self.scenario.houses
        self.obs_dim = self.scenario.houses * self.scenario.demands * self.scenario.levels
        theta = np.array([[np.nan if a.theta is None else a.theta for a in c.team.agents] for c in configs])
        self.theta = np.repeat(theta, self.E, axis=0)  # [B, n]
        self.use_system = np.repeat(np.array([c.reward == "system" for c in configs]), self.E)  # [B]
        # Per-network key for replay sampling: network g = (run k, agent i).
        self.net_keys = np.array([
            rng.derive(rng.seed_keys(c.seed, 1)[0], S_REPLAY, i) for c in configs for i in range(self.n)
        ], dtype=np.uint64)
        gens = []
        for c in configs:
            g = torch.Generator().manual_seed(c.seed)
            gens.extend([g] * self.n)  # agents of a run drawn in order from the run's generator
        sizes = [self.obs_dim, *self.lp.hidden, self.p]
        self.online = StackedMLP(self.G, sizes, gens)
        self.target = StackedMLP(self.G, sizes)
        self.target.load_state_dict(self.online.state_dict())
        # foreach: a few multi-tensor kernels per step instead of a loop of small ops. Not fused=True: the
        # fused CPU kernel vectorises across the stacked networks, so a run's update would depend on its
        # neighbours in the stack (bitwise), breaking "stacked == alone" (tests/core/test_learner.py).
        self.opt = torch.optim.Adam(self.online.parameters(), lr=self.lp.lr, foreach=True)
        M = self.lp.buffer_size
        self.buf_obs = torch.zeros(self.G, M, self.obs_dim)
        self.buf_next = torch.zeros(self.G, M, self.obs_dim)
        self.buf_act = torch.zeros(self.G, M, dtype=torch.long)
        self.buf_rew = torch.zeros(self.G, M)
        self.buf_ptr = 0
        self.buf_size = 0
        self._group_offset = torch.arange(self.G)[:, None] * M  # row of network g's memory in the flat buffers
        self.rounds_done = 0
        self.updates = 0
        self.env_steps = 0
        self.curves: list[list[dict]] = [[] for _ in configs]

    def q_values(self, belief: np.ndarray, net: StackedMLP | None = None) -> np.ndarray:
        return q_values(net or self.online, belief, self.K, self.n)

    @property
    def episodes_done(self) -> int:
        return self.rounds_done * self.E

    @property
    def total_rounds(self) -> int:
        return self.configs[0].rounds

    def episode_keys(self, round_idx: int) -> np.ndarray:
        ids = round_idx * self.E + np.arange(self.E)
        return np.concatenate([rng.seed_keys(c.seed, ids) for c in self.configs])

    def run_round(self) -> list[list[dict]]:
        """Algorithm 1, lines 3-11, for E episodes of every run. Returns the new curve rows per run."""
        h = self.scenario.horizon
        state = env.reset(self.episode_keys(self.rounds_done), self.params)
        eps = epsilon_at(self.lp, self.episodes_done, self.configs[0].episodes)
        B = self.params.batch
        belief_r = np.zeros((B, self.n, h))
        system_r = np.zeros((B, h))
        x = grouped_inputs(state.belief, self.K, self.n)  # the networks' inputs, made once per step
        for t in range(h):
            u = rng.uniform(rng.derive(state.keys, S_ACT, t), 0, (self.n, 3))
            choice = decide(q_values(self.online, state.belief, self.K, self.n, x), self.theta, u[..., 0])
            actions = epsilon_greedy(choice, eps, u[..., 1], u[..., 2], self.p)
            state, info = env.step(state, actions, self.params)
            reward = np.where(self.use_system[:, None], info.system_reward[:, None], info.belief_reward)
            x_next = grouped_inputs(state.belief, self.K, self.n)
            self.store_grouped(x, actions, reward, x_next)
            x = x_next
            self.env_steps += 1
            if self.buf_size >= self.lp.learning_starts and self.env_steps % self.lp.train_every == 0:
                self.update()
            belief_r[:, :, t] = info.belief_reward
            system_r[:, t] = info.system_reward
        new_rows = self.record(belief_r, system_r, eps)
        self.rounds_done += 1
        return new_rows

    def store(self, obs, actions, reward, next_obs) -> None:
        self.store_grouped(grouped_inputs(obs, self.K, self.n), actions, reward,
                           grouped_inputs(next_obs, self.K, self.n))

    def store_grouped(self, x: torch.Tensor, actions, reward, x_next: torch.Tensor) -> None:
        """Append E transitions to every network's memory (inputs already grouped, [G, E, obs])."""
        E, M = self.E, self.lp.buffer_size
        act = torch.from_numpy(to_groups(actions, self.K, self.n).astype(np.int64))
        rew = torch.from_numpy(to_groups(reward, self.K, self.n).astype(np.float32))
        start, done = self.buf_ptr, 0
        while done < E:  # contiguous slices of the ring buffer (two when it wraps)
            m = min(E - done, M - start)
            sl, src = slice(start, start + m), slice(done, done + m)
            self.buf_obs[:, sl] = x[:, src]
            self.buf_next[:, sl] = x_next[:, src]
            self.buf_act[:, sl] = act[:, src]
            self.buf_rew[:, sl] = rew[:, src]
            done += m
            start = (start + m) % M
        self.buf_ptr = (self.buf_ptr + E) % M
        self.buf_size = min(self.buf_size + E, M)

    def update(self) -> None:
        """Algorithm 1 line 10 with Eq. 5: one minibatch step for every agent's own network."""
        bs = self.lp.batch_size
        u = rng.uniform(rng.derive(self.net_keys, self.updates), 0, (bs,))
        idx = torch.from_numpy(np.minimum((u * self.buf_size).astype(np.int64), self.buf_size - 1))
        flat = (idx + self._group_offset).view(-1)  # network g samples only its own memory
        shape = (self.G, bs)
        obs = self.buf_obs.view(-1, self.obs_dim).index_select(0, flat).view(*shape, -1)
        nxt = self.buf_next.view(-1, self.obs_dim).index_select(0, flat).view(*shape, -1)
        act = self.buf_act.view(-1).index_select(0, flat).view(shape)
        rew = self.buf_rew.view(-1).index_select(0, flat).view(shape)
        with torch.no_grad():
            target = rew + self.gamma * self.target(nxt).max(-1).values
        q = self.online(obs).gather(-1, act[..., None]).squeeze(-1)
        loss = ((q - target) ** 2).mean(dim=1).sum()  # sum over networks keeps their gradients apart
        self.opt.zero_grad(set_to_none=True)
        loss.backward()
        self.opt.step()
        self.updates += 1
        if self.updates % self.lp.target_every == 0:
            self.target.load_state_dict(self.online.state_dict())

    def record(self, belief_r: np.ndarray, system_r: np.ndarray, eps: float) -> list[list[dict]]:
        g = self.scenario.discount
        b_ret = discounted(belief_r, g)  # [B, n]
        s_ret = discounted(system_r, g)  # [B]
        out = []
        for k, cfg in enumerate(self.configs):
            rows = []
            for e in range(self.E):
                ep = self.episodes_done + e
                if ep >= cfg.episodes:
                    break
                r = k * self.E + e
                rows.append({
                    "episode": ep,
                    "system_score": float(s_ret[r]),
                    "belief_reward": float(b_ret[r].mean()),
                    "agent_belief_rewards": [float(x) for x in b_ret[r]],
                    "epsilon": eps,
                })
            self.curves[k].extend(rows)
            out.append(rows)
        return out

    @property
    def finished(self) -> bool:
        return self.rounds_done >= self.total_rounds

    # -- checkpoints: the full learner state of one run, sliced out of the stack
    def run_state(self, k: int) -> dict:
        sl = slice(k * self.n, (k + 1) * self.n)
        opt_state = self.opt.state_dict()
        return {
            "online": [p.detach()[sl].clone() for p in self.online.parameters()],
            "target": [p.detach()[sl].clone() for p in self.target.parameters()],
            "adam": [
                {key: (v[sl].clone() if v.dim() > 0 else v.clone()) for key, v in opt_state["state"][i].items()}
                for i in range(len(list(self.online.parameters()))) if i in opt_state["state"]
            ],
            "buffer": {
                "obs": self.buf_obs[sl, : self.buf_size].clone(),
                "next": self.buf_next[sl, : self.buf_size].clone(),
                "act": self.buf_act[sl, : self.buf_size].clone(),
                "rew": self.buf_rew[sl, : self.buf_size].clone(),
                "ptr": self.buf_ptr,
                "size": self.buf_size,
            },
            "counters": {"rounds_done": self.rounds_done, "updates": self.updates, "env_steps": self.env_steps},
            "curve": self.curves[k],
        }

    def load_run_state(self, k: int, st: dict) -> None:
        sl = slice(k * self.n, (k + 1) * self.n)
        c = st["counters"]
        if k > 0 and (c["rounds_done"], c["updates"]) != (self.rounds_done, self.updates):
            raise ValueError("resume: stacked runs must be resumed from checkpoints at the same episode")
        with torch.no_grad():
            for p, v in zip(self.online.parameters(), st["online"], strict=True):
                p[sl] = v
            for p, v in zip(self.target.parameters(), st["target"], strict=True):
                p[sl] = v
        params = list(self.online.parameters())
        if st["adam"]:
            if not self.opt.state:
                # Materialise Adam's state tensors so they can be sliced into.
                for p in params:
                    self.opt.state[p] = {"step": torch.tensor(0.0), "exp_avg": torch.zeros_like(p),
                                         "exp_avg_sq": torch.zeros_like(p)}
            for p, s in zip(params, st["adam"], strict=True):
                for key, v in s.items():
                    if v.dim() > 0:
                        self.opt.state[p][key][sl] = v
                    else:
                        self.opt.state[p][key] = v.clone()
        b = st["buffer"]
        size = b["size"]
        self.buf_obs[sl, :size], self.buf_next[sl, :size] = b["obs"], b["next"]
        self.buf_act[sl, :size], self.buf_rew[sl, :size] = b["act"], b["rew"]
        self.buf_ptr, self.buf_size = b["ptr"], size
        self.rounds_done, self.updates, self.env_steps = c["rounds_done"], c["updates"], c["env_steps"]
        self.curves[k] = list(st["curve"])


def rolling(values: list[float] | np.ndarray, window: int = 20) -> tuple[np.ndarray, np.ndarray]:
    """Trailing mean and std over the last `window` episodes (fewer at the start)."""
    x = np.asarray(values, dtype=float)
    mean, std = np.empty_like(x), np.empty_like(x)
    c1 = np.concatenate([[0.0], np.cumsum(x)])
    c2 = np.concatenate([[0.0], np.cumsum(x * x)])
    for_idx = np.arange(len(x))
    lo = np.maximum(0, for_idx - window + 1)
    cnt = for_idx - lo + 1
    mean[:] = (c1[for_idx + 1] - c1[lo]) / cnt
    var = (c2[for_idx + 1] - c2[lo]) / cnt - mean**2
    std[:] = np.sqrt(np.maximum(var, 0.0))
    return mean, std


def curve_table(curve: list[dict], window: int = 20) -> list[dict]:
    """Curve rows with rolling mean/std of the system score and belief reward, flat for CSV."""
    if not curve:
        return []
    sm, ss = rolling([r["system_score"] for r in curve], window)
    bm, bs = rolling([r["belief_reward"] for r in curve], window)
    out = []
    for i, r in enumerate(curve):
        row = {"episode": r["episode"], "system_score": r["system_score"], "belief_reward": r["belief_reward"]}
        for a, v in enumerate(r["agent_belief_rewards"]):
            row[f"belief_reward_a{a}"] = v
        row.update({
            "epsilon": r["epsilon"],
            "system_score_mean20": sm[i], "system_score_std20": ss[i],
            "belief_reward_mean20": bm[i], "belief_reward_std20": bs[i],
        })
        out.append(row)
    return out


def replace_config(cfg: TrainConfig, **changes) -> TrainConfig:
    return dataclasses.replace(cfg, **changes).validate()
