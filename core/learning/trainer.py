"""What every learner shares: K runs (teams x seeds) stacked, Algorithm 1's episode loop, each agent's
own networks, memory and Adam state, the learning curve and the checkpointed state. A learner
algorithm (core/learning/algorithms/paper.py, vdn.py, guided.py, qmix.py) subclasses `Trainer` and says how a
minibatch becomes a loss (`loss`), and, if it keeps something beside each transition, what (`extras` of the
state it leaves, `next_extras` of the state it reaches), and may reschedule exploration (`epsilon`).

Layout: the env batch is run-major [B = K*E, n, ...] (run k owns rows k*E..k*E+E-1); the networks
are [G = K*n, E, ...]. Every agent has its own Q-network, target network, replay memory and Adam
state, stored stacked (core.learning.qnet) but never mixed: the loss is a sum of per-network terms
(per-run terms for centralised training) and Adam is elementwise, so a run trains exactly as it
would alone. Randomness is counter-based (core.model.rng), keyed by each run's seed: a run gets the
same draws alone or stacked, and a run resumed from a checkpoint continues exactly.
"""

from __future__ import annotations

import numpy as np
import torch

from core.learning.config import LearnerParams, TrainConfig, epsilon_at, stack_key
from core.learning.curves import discounted
from core.learning.inputs import from_groups, make_net, q_values, state_inputs, to_groups
from core.learning.memory import Batch, ReplayMemory
from core.learning.qnet import StackedAdam, StackedMLP
from core.model import env, rng
from core.model.policies import decide, epsilon_greedy

S_ACT, S_REPLAY = 7001, 7002


class Trainer:
    algorithm = ""  # the name in LearnerParams.algorithm (core.learning.learner.ALGORITHMS)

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
        # Per-network key for replay sampling: network g = (run k, agent i) samples its own memory.
        self.net_keys = np.array([
            rng.derive(rng.seed_keys(c.seed, 1)[0], S_REPLAY, i) for c in configs for i in range(self.n)
        ], dtype=np.uint64)
        self.sample_keys = self.net_keys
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
        self.memory = ReplayMemory(self.G, self.lp.buffer_size, self.obs_dim, self.extra_width)
        self.rounds_done = 0
        self.updates = 0
        self.env_steps = 0
        self.curves: list[list[dict]] = [[] for _ in configs]

    # -- what an algorithm provides
    extra_width = 0  # numbers it keeps beside each transition, per agent (extras, then next_extras)

    def extras(self, state: env.EnvState, t: int) -> np.ndarray | None:
        """[B, n, X] kept beside the transition about to be taken from `state` at step t."""
        return None

    def next_extras(self, state: env.EnvState) -> np.ndarray | None:
        """[B, n, Y] kept beside a transition, of the `state` it reaches (n_step steps on); X + Y = extra_width."""
        return None

    def loss(self, batch: Batch) -> torch.Tensor:
        raise NotImplementedError

    # -- shared pieces an algorithm's loss uses
    def td_target(self, batch: Batch) -> tuple[torch.Tensor, torch.Tensor]:
        """(Q_online(x) [G, bs, p], max_a' Q_target(x', a') [G, bs] or Double DQN's, times cont)."""
        q_all, v_next = self.next_values(batch)
        return q_all, batch.cont * v_next

    def next_values(self, batch: Batch) -> tuple[torch.Tensor, torch.Tensor]:
        """(Q_online(x) [G, bs, p], max_a' Q_target(x', a') [G, bs] or Double DQN's; not yet times cont)."""
        with torch.no_grad():
            q_next = self.target(batch.nxt)
        if self.lp.target == "double":  # the online network picks, on both halves in one forward
            bs = batch.obs.shape[1]
            q_both = self.online(torch.cat([batch.obs, batch.nxt], dim=1))
            with torch.no_grad():
                best = q_both[:, bs:].detach().argmax(-1, keepdim=True)
                v_next = q_next.gather(-1, best).squeeze(-1)
            return q_both[:, :bs], v_next
        return self.online(batch.obs), q_next.max(-1).values

    def td_error(self, q: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
        if self.lp.loss == "huber":
            return torch.nn.functional.smooth_l1_loss(q, target, reduction="none")
        if self.lp.loss == "hysteretic":  # an error toward a lower value counts hysteretic_beta of one toward a higher
            return torch.where(target < q, self.lp.hysteretic_beta, 1.0) * (q - target) ** 2
        return (q - target) ** 2

    # -- the loop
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

    @property
    def progress(self) -> float:
        """The share of this run's episodes done, 0..1 (schedules read it)."""
        return min(1.0, self.episodes_done / self.configs[0].episodes)

    def epsilon(self) -> float:
        """The exploration rate of this round's episodes (ε-greedy; a learner may reschedule it)."""
        return epsilon_at(self.lp, self.episodes_done, self.configs[0].episodes)

    def learning_rate(self) -> float:
        """Adam's step size for this round's updates (lr_schedule)."""
        return self.lp.lr * (1.0 - self.progress) if self.lp.lr_schedule == "linear" else self.lp.lr

    def episode_keys(self, round_idx: int) -> np.ndarray:
        ids = round_idx * self.E + np.arange(self.E)
        return np.concatenate([rng.seed_keys(c.seed, ids) for c in self.configs])

    def run_round(self) -> list[list[dict]]:
        """Algorithm 1, lines 3-11, for E episodes of every run. Returns the new curve rows per run."""
        h = self.scenario.horizon
        state = env.reset(self.episode_keys(self.rounds_done), self.params)
        eps = self.epsilon()
        self.opt.lr = self.learning_rate()
        B = self.params.batch
        belief_r = np.zeros((B, self.n, h))
        system_r = np.zeros((B, h))
        x = self.inputs(state)  # the networks' inputs, made once per step
        window: list[tuple] = []  # the steps whose n_step-step transition is not complete yet
        for t in range(h):
            extra = self.extras(state, t)
            u = rng.uniform(rng.derive(state.keys, S_ACT, t), 0, (self.n, 3))
            choice = decide(q_values(self.online, state, self.K, self.n, x), self.theta, u[..., 0])
            actions = epsilon_greedy(choice, eps, u[..., 1], u[..., 2], self.p)
            state, info = env.step(state, actions, self.params)
            sys_r = np.where(self.on_completion, (info.system_reward >= 1.0).astype(float), info.system_reward)
            reward = np.where(self.use_system[:, None], sys_r[:, None], info.belief_reward)
            x_next = self.inputs(state)
            window.append((x, to_groups(actions, self.K, self.n), to_groups(reward, self.K, self.n),
                           None if extra is None else to_groups(extra, self.K, self.n)))
            while len(window) == self.lp.n_step or (t == h - 1 and window):  # n_step 1: every step, Eq. 4-5
                self.store_window(window, x_next, t == h - 1, state)
                window.pop(0)
            x = x_next
            self.env_steps += 1
            if self.memory.size >= self.lp.first_update_at and self.env_steps % self.lp.train_every == 0:
                for _ in range(self.lp.updates_per_step):
                    self.update()
            belief_r[:, :, t] = info.belief_reward
            system_r[:, t] = info.system_reward
        new_rows = self.record(belief_r, system_r, eps)
        self.rounds_done += 1
        return new_rows

    def store_window(self, window: list[tuple], x_next: torch.Tensor, at_end: bool,
                     state_next: env.EnvState | None = None) -> None:
        """Store the transition of window[0]: its m = len(window) rewards' discounted sum, the inputs m steps on
        (of `state_next`), and cont γ^(m-1) (the target's γ makes it γ^m), 0 if the window reaches a finite
        horizon's last step. m = 1 stores the step's own reward and cont 1 (or 0): Eq. 4-5's transition exactly."""
        m = len(window)
        ret = window[0][2] if m == 1 else sum(self.gamma**k * w[2] for k, w in enumerate(window))
        cont = 0.0 if self.finite and at_end else self.gamma ** (m - 1)
        x, act, _, extra = window[0]
        nxt = None if state_next is None else self.next_extras(state_next)
        if nxt is not None:
            nxt = to_groups(nxt, self.K, self.n)
            extra = nxt if extra is None else np.concatenate([extra, nxt], axis=-1)
        self.memory.store(x, act, ret, x_next, cont, extra)

    def update(self) -> None:
        """Algorithm 1 line 10: one minibatch step for every agent's own network, by the algorithm's loss."""
        batch = self.memory.sample(self.sample_keys, self.updates, self.lp.batch_size)
        loss = self.loss(batch)
        self.opt.zero_grad(set_to_none=True)
        loss.backward()
        self.opt.step()
        self.updates += 1
        if self.updates % self.lp.target_every == 0:
            self.sync_target()

    def sync_target(self) -> None:
        """Copy the online networks into the target networks (and whatever else an algorithm keeps a target of)."""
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
                rows.append({"episode": ep, "system_score": float(s_ret[r]), "belief_reward": float(b_ret[r].mean()),
                             "agent_belief_rewards": [float(x) for x in b_ret[r]], "epsilon": eps})
            self.curves[k].extend(rows)
            out.append(rows)
        return out

    @property
    def finished(self) -> bool:
        return self.rounds_done >= self.total_rounds

    def run(self) -> Trainer:
        """Train to the end in this process, nothing reported (core.experiments.pipeline.run adds progress,
        stops and checkpoints)."""
        while not self.finished:
            self.run_round()
        return self

    # -- checkpoints: the full learner state of one run, sliced out of the stack
    def run_state(self, k: int) -> dict:
        sl = slice(k * self.n, (k + 1) * self.n)
        return {
            "online": [p.detach()[sl].clone() for p in self.online.parameters()],
            "target": [p.detach()[sl].clone() for p in self.target.parameters()],
            "adam": self.adam_state(self.online.parameters(), sl),
            "buffer": self.memory.state(sl),
            "counters": {"rounds_done": self.rounds_done, "updates": self.updates, "env_steps": self.env_steps},
            "curve": self.curves[k],
        }

    def adam_state(self, params, sl: slice) -> list[dict]:
        """The Adam state of rows `sl` of `params` (stacked parameters), for a checkpoint."""
        return [{key: (v[sl].clone() if v.dim() > 0 else v.clone()) for key, v in self.opt.state[p].items()}
                for p in params if p in self.opt.state]

    def load_adam_state(self, params, states: list[dict], sl: slice) -> None:
        """Write a checkpoint's Adam state (adam_state) into rows `sl` of `params`; none saved, none written."""
        if not states:
            return
        for p, s in zip(list(params), states, strict=True):
            state = self.opt._state(p)  # materialised, so it can be sliced into
            for key, v in s.items():
                if v.dim() > 0:
                    state[key][sl] = v
                else:
                    state[key] = v.clone()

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
        self.load_adam_state(self.online.parameters(), st["adam"], sl)
        self.memory.load(sl, st["buffer"])
        self.rounds_done, self.updates, self.env_steps = c["rounds_done"], c["updates"], c["env_steps"]
        self.curves[k] = list(st["curve"])


__all__ = ["Batch", "LearnerParams", "S_ACT", "S_REPLAY", "TrainConfig", "Trainer", "from_groups", "to_groups"]
