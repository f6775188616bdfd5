"""The baseline htlab is measured against: independent DQN per agent, written the way a
user of standard tools would write it, in the style of CleanRL's `dqn.py`.

One environment, stepped through the PettingZoo adapter (core.model.pettingzoo_env); per
agent one `torch.nn.Sequential` Q-network, a target network, an Adam optimizer and
a replay memory; epsilon-greedy actions from the agent's own network; one gradient
update per agent per environment step once `learning_starts` transitions are stored;
a hard target copy every `target_every` updates.

It is meant to be honest, not a straw man: the replay memory is preallocated numpy
(no Python lists of tuples), action selection runs under `torch.no_grad()`, tensors
are made with `torch.from_numpy` (no copies), and the hyperparameters are the batched
learner's own (core.learning.config.LearnerParams), so both do the same work per update.
What it does not do is what standard tools do not do: batch agents, episodes or
teams into one array operation.
"""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np
import torch
from torch import nn

from core.learning.config import LearnerParams
from core.learning.qnet import StackedMLP
from core.model.pettingzoo_env import HTParallelEnv
from core.spec.specs import ScenarioSpec, TeamSpec


def q_network(obs_dim: int, hidden: tuple[int, ...], n_actions: int) -> nn.Sequential:
    layers: list[nn.Module] = []
    fan_in = obs_dim
    for h in hidden:
        layers += [nn.Linear(fan_in, h), nn.ReLU()]
        fan_in = h
    layers.append(nn.Linear(fan_in, n_actions))
    return nn.Sequential(*layers)


class ReplayBuffer:
    """A ring buffer of (obs, action, reward, next_obs), one per agent (no dones: the
    adapter never terminates an episode, it only truncates at the horizon)."""

    def __init__(self, size: int, obs_dim: int):
        self.obs = np.zeros((size, obs_dim), dtype=np.float32)
        self.next_obs = np.zeros((size, obs_dim), dtype=np.float32)
        self.actions = np.zeros(size, dtype=np.int64)
        self.rewards = np.zeros(size, dtype=np.float32)
        self.size, self.ptr, self.full = size, 0, False

    def add(self, obs, next_obs, action: int, reward: float) -> None:
        self.obs[self.ptr] = obs
        self.next_obs[self.ptr] = next_obs
        self.actions[self.ptr] = action
        self.rewards[self.ptr] = reward
        self.ptr = (self.ptr + 1) % self.size
        self.full = self.full or self.ptr == 0

    def __len__(self) -> int:
        return self.size if self.full else self.ptr

    def sample(self, batch_size: int, rng: np.random.Generator):
        idx = rng.integers(0, len(self), batch_size)
        return (torch.from_numpy(self.obs[idx]), torch.from_numpy(self.actions[idx]),
                torch.from_numpy(self.rewards[idx]), torch.from_numpy(self.next_obs[idx]))


class BaselineDQN:
    """Independent DQN per agent on one PettingZoo environment (CleanRL dqn.py, per agent)."""

    def __init__(self, scenario: ScenarioSpec, team: TeamSpec, lp: LearnerParams, total_steps: int,
                 seed: int = 0, reward: str = "belief"):
        self.env = HTParallelEnv(scenario, team, reward=reward, seed=seed)
        self.scenario, self.team, self.lp = scenario, team, lp
        self.total_steps = total_steps
        self.gamma = lp.discount(scenario)
        self.agents = list(self.env.possible_agents)
        obs_dim = self.env.observation_space(self.agents[0]).shape[0]
        n_act = self.env.action_space(self.agents[0]).n
        torch.manual_seed(seed)
        self.rng = np.random.default_rng(seed)
        self.q = {a: q_network(obs_dim, lp.hidden, n_act) for a in self.agents}
        self.target = {a: q_network(obs_dim, lp.hidden, n_act) for a in self.agents}
        for a in self.agents:
            self.target[a].load_state_dict(self.q[a].state_dict())
        self.opt = {a: torch.optim.Adam(self.q[a].parameters(), lr=lp.lr) for a in self.agents}
        self.rb = {a: ReplayBuffer(lp.buffer_size, obs_dim) for a in self.agents}
        self.n_actions = n_act
        self.steps = 0
        self.updates = 0
        self.obs, _ = self.env.reset(seed=seed)

    def epsilon(self, step: int) -> float:
        duration = max(1.0, self.lp.eps_fraction * self.total_steps)
        slope = (self.lp.eps_end - self.lp.eps_start) / duration
        return max(slope * step + self.lp.eps_start, self.lp.eps_end)

    def act(self, obs: dict, eps: float) -> dict:
        actions = {}
        for a in self.agents:
            if self.rng.random() < eps:
                actions[a] = int(self.rng.integers(self.n_actions))
            else:
                with torch.no_grad():
                    actions[a] = int(self.q[a](torch.from_numpy(obs[a])).argmax().item())
        return actions

    def update(self, a: str) -> None:
        obs, act, rew, nxt = self.rb[a].sample(self.lp.batch_size, self.rng)
        with torch.no_grad():
            td_target = rew + self.gamma * self.target[a](nxt).max(dim=1).values
        old_val = self.q[a](obs).gather(1, act[:, None]).squeeze(1)
        loss = nn.functional.mse_loss(old_val, td_target)
        self.opt[a].zero_grad(set_to_none=True)
        loss.backward()
        self.opt[a].step()

    def step(self) -> None:
        actions = self.act(self.obs, self.epsilon(self.steps))
        next_obs, rewards, _, truncations, _ = self.env.step(actions)
        for a in self.agents:
            self.rb[a].add(self.obs[a], next_obs[a], actions[a], rewards[a])
        self.steps += 1
        if len(self.rb[self.agents[0]]) >= self.lp.learning_starts and self.steps % self.lp.train_every == 0:
            for a in self.agents:
                self.update(a)
            self.updates += 1
            if self.updates % self.lp.target_every == 0:
                for a in self.agents:
                    self.target[a].load_state_dict(self.q[a].state_dict())
        if any(truncations.values()):
            next_obs, _ = self.env.reset()
        self.obs = next_obs

    def train(self, steps: int, every: int = 0, callback: Callable[[BaselineDQN], None] | None = None) -> float:
        """Run `steps` environment steps; returns the training wall time, the callback's time excluded."""
        spent = 0.0
        t0 = time.perf_counter()
        for _ in range(steps):
            self.step()
            if callback is not None and every and self.steps % every == 0:
                spent += time.perf_counter() - t0
                callback(self)
                t0 = time.perf_counter()
        return spent + time.perf_counter() - t0

    def stacked_net(self) -> StackedMLP:
        """The agents' online networks as one StackedMLP, for core.evaluation.evaluate's protocol."""
        lins = [[m for m in self.q[a] if isinstance(m, nn.Linear)] for a in self.agents]
        sizes = [lins[0][0].in_features] + [m.out_features for m in lins[0]]
        net = StackedMLP(len(self.agents), sizes)
        with torch.no_grad():
            for layer, (w, b) in enumerate(zip(net.weights, net.biases, strict=True)):
                for g, agent_layers in enumerate(lins):
                    w[g] = agent_layers[layer].weight.T
                    b[g, 0] = agent_layers[layer].bias
        return net
