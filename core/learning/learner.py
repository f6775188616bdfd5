"""Decentralised deep Q-learning on beliefs (Algorithm 1), batched over agents and teams.

Reads top to bottom like CleanRL's dqn.py: a config dataclass, then `Trainer`
whose `run_round()` is Algorithm 1's episode loop for E parallel episodes of
each of K stacked runs (teams x seeds). Every agent has its own Q-network,
target network, replay memory and Adam state; they are stored stacked
(core.learning.qnet) but never mix: an agent's update reads only its own memory.

Randomness is counter-based (core.model.rng), keyed by each run's seed: a run gets
identical draws whether it is trained alone or stacked with others, and a run
resumed from a checkpoint continues exactly as if it had never stopped.

Options beyond Algorithm 1 (LearnerParams; docs/model.md, "Learner ablations"): inputs besides the
belief that the agent knows itself (teammates' houses from this step's message headers, a clock),
a finite-horizon target, Double DQN, the Huber loss, and `mixer = "vdn"`, a separately named
learner with centralised training (the run's agents' Q summed in the loss) and decentralised
execution (each agent still acts on its own network and inputs).
"""

from __future__ import annotations

import numpy as np
import torch

from core.learning import inputs as agent_inputs
from core.learning.config import (  # noqa: F401  (re-exported: callers import them from here)
    HORIZONS,
    LOSSES,
    MIXERS,
    REWARDS,
    TARGETS,
    LearnerParams,
    TrainConfig,
    config_from_dict,
    epsilon_at,
    replace_config,
    stack_key,
)
from core.learning.curves import curve_table, discounted  # noqa: F401  (re-exported: callers import them from here)
from core.learning.qnet import StackedAdam, StackedMLP
from core.model import env, rng
from core.model.policies import decide, epsilon_greedy
from core.spec.specs import ScenarioSpec

S_ACT, S_REPLAY = 7001, 7002


# Layout: the env batch is run-major [B = K*E, n, ...]; the networks are [G = K*n, E, ...].
def to_groups(x: np.ndarray, K: int, n: int) -> np.ndarray:
    E = x.shape[0] // K
    return x.reshape((K, E, n) + x.shape[2:]).swapaxes(1, 2).reshape((K * n, E) + x.shape[2:])


def from_groups(x: np.ndarray, K: int, n: int) -> np.ndarray:
    E = x.shape[1]
    return x.reshape((K, n, E) + x.shape[2:]).swapaxes(1, 2).reshape((K * E, n) + x.shape[2:])


def grouped_inputs(belief: np.ndarray, K: int, n: int, extra: np.ndarray | None = None) -> torch.Tensor:
    """[G = K*n, E, F] float32 network inputs: every agent's own belief (then its extra inputs,
    [B, n, F'], if any), grouped by network, in one copy (layout change and float32 together)."""
    B = belief.shape[0]
    E = B // K
    flat = belief.reshape(B, n, -1)
    if extra is not None:
        flat = np.concatenate([flat, extra], axis=-1)
    x = flat.reshape(K, E, n, -1).transpose(0, 2, 1, 3)
    out = np.empty(x.shape, dtype=np.float32)
    np.copyto(out, x, casting="same_kind")
    return torch.from_numpy(out.reshape(K * n, E, -1))


def make_net(lp: LearnerParams, scenario: ScenarioSpec, n: int, groups: int,
             generators: list[torch.Generator] | None = None) -> StackedMLP:
    """Q-networks for `groups` agents; they remember which inputs they read (state_inputs)."""
    net = StackedMLP(groups, [lp.input_dim(scenario, n), *lp.hidden, scenario.houses], generators)
    net.inputs, net.horizon = lp.inputs, scenario.horizon
    return net


def state_inputs(state: env.EnvState, K: int, n: int, inputs: tuple[str, ...], horizon: int) -> torch.Tensor:
    """The grouped inputs of every agent in `state`: its belief and the optional inputs it knows."""
    houses = state.belief.shape[2]
    extra = agent_inputs.extra_inputs(state, houses, inputs, horizon) if inputs else None
    return grouped_inputs(state.belief, K, n, extra)


def q_values(net: StackedMLP, x: np.ndarray | env.EnvState, K: int, n: int,
             inputs: torch.Tensor | None = None) -> np.ndarray:
    """[B, n, p] Q-values of every agent's own network on its own inputs. `x` is the belief
    [B, n, p, D, L], or the EnvState (needed when the network reads more than the belief)."""
    if inputs is None:
        extra = getattr(net, "inputs", ())
        if isinstance(x, env.EnvState):
            inputs = state_inputs(x, K, n, extra, getattr(net, "horizon", 1))
        elif extra:
            raise ValueError(f"q_values: this network also reads {list(extra)}: pass the EnvState, not the belief")
        else:
            inputs = grouped_inputs(x, K, n)
    with torch.no_grad():
        q = net(inputs)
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
        self.obs_dim = self.lp.input_dim(self.scenario, self.n)
        self.finite = self.lp.horizon == "finite"
        theta = np.array([[np.nan if a.theta is None else a.theta for a in c.team.agents] for c in configs])
        self.theta = np.repeat(theta, self.E, axis=0)  # [B, n]
        self.use_system = np.repeat(np.array([c.reward != "belief" for c in configs]), self.E)  # [B]
        # "completion": the system reward with system_w = 0 (1 on full completion, else 0; system_w <= 1)
        self.on_completion = np.repeat(np.array([c.reward == "completion" for c in configs]), self.E)  # [B]
        # Per-network key for replay sampling: network g = (run k, agent i).
        self.net_keys = np.array([
            rng.derive(rng.seed_keys(c.seed, 1)[0], S_REPLAY, i) for c in configs for i in range(self.n)
        ], dtype=np.uint64)
        # Independent: network g samples its own memory with its own key. VDN: a run's agents share
        # the first agent's key, so they read the same joint transitions (the memories are in lockstep).
        self.sample_keys = np.repeat(self.net_keys[::self.n], self.n) if self.lp.mixer == "vdn" else self.net_keys
        gens = []
        for c in configs:
            g = torch.Generator().manual_seed(c.seed)
            gens.extend([g] * self.n)  # agents of a run drawn in order from the run's generator
        self.online = make_net(self.lp, self.scenario, self.n, self.G, gens)
        self.target = make_net(self.lp, self.scenario, self.n, self.G)
        self.target.load_state_dict(self.online.state_dict())
        # One compiled pass per parameter tensor (qnet.StackedAdam). Not torch's fused=True: that CPU kernel
        # rounds an element differently by where it sits in the stacked tensor, so a run's update would depend
        # on its neighbours in the stack (bitwise), breaking "stacked == alone" (tests/core/test_learner.py).
        self.opt = StackedAdam(self.online.parameters(), lr=self.lp.lr)
        M, F = self.lp.buffer_size, self.obs_dim
        # One replay memory row per transition: [obs (F), next obs (F), action, reward, cont], so a minibatch
        # of every network is one gather. cont is 0 where the target must not bootstrap (the horizon); the
        # action is stored as a float (exact: houses < 2^24).
        self.buf = torch.zeros(self.G, M, 2 * F + 3)
        self._A, self._R, self._C = 2 * F, 2 * F + 1, 2 * F + 2
        self.buf[..., self._C] = 1.0
        self.buf_obs, self.buf_next = self.buf[..., :F], self.buf[..., F:2 * F]  # views
        self.buf_rew, self.buf_cont = self.buf[..., self._R], self.buf[..., self._C]
        self.buf_ptr = 0
        self.buf_size = 0
        self._group_offset = torch.arange(self.G)[:, None] * M  # row of network g's memory in the flat buffers
        self.rounds_done = 0
        self.updates = 0
        self.env_steps = 0
        self.curves: list[list[dict]] = [[] for _ in configs]

    @property
    def buf_act(self) -> torch.Tensor:
        """[G, M] int64 actions of the replay memory (a copy)."""
        return self.buf[..., self._A].long()

    def q_values(self, x: np.ndarray | env.EnvState, net: StackedMLP | None = None) -> np.ndarray:
        return q_values(net or self.online, x, self.K, self.n)

    def inputs(self, state: env.EnvState) -> torch.Tensor:
        return state_inputs(state, self.K, self.n, self.lp.inputs, self.scenario.horizon)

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
        x = self.inputs(state)  # the networks' inputs, made once per step
        for t in range(h):
            u = rng.uniform(rng.derive(state.keys, S_ACT, t), 0, (self.n, 3))
            choice = decide(q_values(self.online, state, self.K, self.n, x), self.theta, u[..., 0])
            actions = epsilon_greedy(choice, eps, u[..., 1], u[..., 2], self.p)
            state, info = env.step(state, actions, self.params)
            sys_r = np.where(self.on_completion, (info.system_reward >= 1.0).astype(float), info.system_reward)
            reward = np.where(self.use_system[:, None], sys_r[:, None], info.belief_reward)
            x_next = self.inputs(state)
            self.store_grouped(x, actions, reward, x_next, 0.0 if self.finite and t == h - 1 else 1.0)
            x = x_next
            self.env_steps += 1
            if self.buf_size >= self.lp.learning_starts and self.env_steps % self.lp.train_every == 0:
                self.update()
            belief_r[:, :, t] = info.belief_reward
            system_r[:, t] = info.system_reward
        new_rows = self.record(belief_r, system_r, eps)
        self.rounds_done += 1
        return new_rows

    def store(self, obs, actions, reward, next_obs, cont: float = 1.0) -> None:
        self.store_grouped(grouped_inputs(obs, self.K, self.n), actions, reward,
                           grouped_inputs(next_obs, self.K, self.n), cont)

    def store_grouped(self, x: torch.Tensor, actions, reward, x_next: torch.Tensor, cont: float = 1.0) -> None:
        """Append E transitions to every network's memory (inputs already grouped, [G, E, obs]);
        cont 0 marks the horizon's last step (no bootstrap under a finite horizon)."""
        E, M = self.E, self.lp.buffer_size
        tail = np.empty((self.G, E, 3), dtype=np.float32)
        tail[..., 0] = to_groups(actions, self.K, self.n)
        tail[..., 1] = to_groups(reward, self.K, self.n)
        tail[..., 2] = cont
        rows = torch.cat([x, x_next, torch.from_numpy(tail)], dim=-1)  # [G, E, 2F + 3]: the memory's rows
        start, done = self.buf_ptr, 0
        while done < E:  # contiguous slices of the ring buffer (two when it wraps)
            m = min(E - done, M - start)
            self.buf[:, start:start + m] = rows[:, done:done + m]
            done += m
            start = (start + m) % M
        self.buf_ptr = (self.buf_ptr + E) % M
        self.buf_size = min(self.buf_size + E, M)

    def update(self) -> None:
        """Algorithm 1 line 10 with Eq. 5: one minibatch step for every agent's own network."""
        bs, K, n = self.lp.batch_size, self.K, self.n
        vdn = self.lp.mixer == "vdn"
        u = rng.uniform(rng.derive(self.sample_keys, self.updates), 0, (bs,))
        idx = torch.from_numpy(np.minimum((u * self.buf_size).astype(np.int64), self.buf_size - 1))
        flat = (idx + self._group_offset).view(-1)  # network g samples only its own memory
        F = self.obs_dim
        rows = self.buf.view(-1, self.buf.shape[-1]).index_select(0, flat).view(self.G, bs, -1)  # one gather
        # contiguous copies: bmm's backward on a strided input takes a slow path (3x at 16 networks)
        obs, nxt = rows[..., :F].contiguous(), rows[..., F:2 * F].contiguous()
        act, rew, cont = rows[..., self._A].long(), rows[..., self._R], rows[..., self._C]
        with torch.no_grad():
            q_next = self.target(nxt)
            v_next = None if self.lp.target == "double" else q_next.max(-1).values
        if v_next is None:  # Double DQN: the online network on both halves in one forward
            q_both = self.online(torch.cat([obs, nxt], dim=1))
            q_all = q_both[:, :bs]
            with torch.no_grad():
                best = q_both[:, bs:].detach().argmax(-1, keepdim=True)
                v_next = q_next.gather(-1, best).squeeze(-1)
        else:
            q_all = self.online(obs)
        v_next = cont * v_next
        q = q_all.gather(-1, act[..., None]).squeeze(-1)
        if vdn:  # Q_tot = sum_i Q_i against mean_i r_i + gamma sum_i max Q_i'
            q = q.view(K, n, bs).sum(1)
            target = rew.view(K, n, bs).mean(1) + self.gamma * v_next.view(K, n, bs).sum(1)
        else:
            target = rew + self.gamma * v_next
        if self.lp.loss == "huber":
            err = torch.nn.functional.smooth_l1_loss(q, target, reduction="none")
        else:
            err = (q - target) ** 2
        loss = err.mean(dim=1).sum()  # sum over networks (runs, for VDN) keeps their gradients apart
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
        return {
            "online": [p.detach()[sl].clone() for p in self.online.parameters()],
            "target": [p.detach()[sl].clone() for p in self.target.parameters()],
            "adam": [
                {key: (v[sl].clone() if v.dim() > 0 else v.clone()) for key, v in self.opt.state[p].items()}
                for p in self.online.parameters() if p in self.opt.state
            ],
            "buffer": {
                "obs": self.buf_obs[sl, : self.buf_size].clone(),
                "next": self.buf_next[sl, : self.buf_size].clone(),
                "act": self.buf[sl, : self.buf_size, self._A].long(),
                "rew": self.buf_rew[sl, : self.buf_size].clone(),
                "cont": self.buf_cont[sl, : self.buf_size].clone(),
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
            for p, s in zip(params, st["adam"], strict=True):
                state = self.opt._state(p)  # materialised, so it can be sliced into
                for key, v in s.items():
                    if v.dim() > 0:
                        state[key][sl] = v
                    else:
                        state[key] = v.clone()
        b = st["buffer"]
        size = b["size"]
        self.buf_obs[sl, :size], self.buf_next[sl, :size] = b["obs"], b["next"]
        self.buf[sl, :size, self._A], self.buf_rew[sl, :size] = b["act"].to(self.buf.dtype), b["rew"]
        if "cont" in b:  # checkpoints written before the finite horizon always bootstrapped
            self.buf_cont[sl, :size] = b["cont"]
        self.buf_ptr, self.buf_size = b["ptr"], size
        self.rounds_done, self.updates, self.env_steps = c["rounds_done"], c["updates"], c["env_steps"]
        self.curves[k] = list(st["curve"])
