"""Potential-guided DQN on beliefs: Algorithm 1's decentralised Q-learning with, in training only, a
second loss that pulls each agent's Q toward what the exact potential says of each of its houses.

Each agent still has its own Q-network on its own belief and its own inputs, its own memory and its
own Adam state, and acts alone on its own network; nothing of the potential reaches it in execution.
In training, beside each transition it stores, for every house a it could have gone to,

    y_a = Q*_t(s, (a, π*_{-i}(s)))                                   (core.potential.qstar)

the exact optimum's value of sending it to a while its teammates play their part of the optimum in
the TRUE state s (`guide_target = "state"`), or their mean over states drawn from its own belief
(`"belief"`: the planner's values, estimated). For the first `guide_fraction` of the episodes its
loss is the mean squared error of Q(x, ·) against y over all houses, alone: regressing on true-state
targets makes Q(x, a) learn E[y_a | x], the potential's value of a under what the agent's inputs
tell it of the state. Then it trains on the paper's TD loss on its own training reward (belief or
system reward: b_th and w shape it as in Algorithm 1), bootstrapping from the network the guidance
made, plus `guide_anchor` times the guidance loss. (Both losses at once from the start pull one
output toward two scales, the potential's system value and the training reward's, and learned
less than either: docs/model.md.)

The targets need the exact potential of the training view (auxiliary houses held at 0, no sudden
event, the scenario's start: core.potential.exact, within its budget). A run whose team is beyond
the budget trains on the TD loss alone (`guided` is False for it: `guidance()` says so)."""

from __future__ import annotations

import dataclasses

import numpy as np
import torch

from core.learning.config import epsilon_at
from core.learning.memory import Batch
from core.learning.trainer import Trainer
from core.model import env, rng
from core.potential import exact
from core.potential.qstar import QStar

S_GUIDE = 7003  # the belief samples of the "belief" target


class GuidedDQN(Trainer):
    algorithm = "guided"

    def __init__(self, configs):
        self.extra_width = configs[0].scenario.houses  # before the memory is made
        super().__init__(configs)
        sols = [exact.solved(env.make_params(c.scenario, c.team, 1, evaluation=False)) for c in self.configs]
        self.guided = np.array([s is not None for s in sols])  # [K]
        self.qstar = QStar(tuple(s for s in sols if s is not None)) if self.guided.any() else None
        slot = np.cumsum(self.guided) - 1  # run k's index among the solved ones
        self._rows = np.repeat(np.arange(self.K), self.E)
        self._slot = slot[self._rows]
        self._mask = torch.from_numpy(np.repeat(self.guided, self.n).astype(np.float32))  # [G]

    def guidance(self) -> list[dict]:
        """Per run: whether the potential guides it, and why not."""
        return [{"guided": bool(g), **({} if g else {"reason": "beyond the exact potential's budget: TD only"})}
                for g in self.guided]

    def guiding(self) -> bool:
        """In the guidance phase: the first guide_fraction of the episodes, on the guidance loss alone."""
        return self.qstar is not None and self.progress < self.lp.guide_fraction

    def epsilon(self) -> float:
        """The paper's schedule, or, with eps_restart, from eps_restart at the TD phase's start back down to
        eps_end over eps_fraction of the TD phase's episodes."""
        if self.lp.eps_restart == 0.0 or self.qstar is None or self.guiding():
            return super().epsilon()
        total = self.configs[0].episodes
        start = self.lp.guide_fraction * total  # the paper's schedule again, over the TD phase's episodes
        return epsilon_at(dataclasses.replace(self.lp, eps_start=self.lp.eps_restart), self.episodes_done - start,
                          total - start)

    def run_round(self) -> list[list[dict]]:
        was = self.guiding()
        rows = super().run_round()
        if was and not self.guiding():
            # the TD phase bootstraps from the network the guidance made, not from a stale copy
            self.sync_target()
        return rows

    def extras(self, state: env.EnvState, t: int) -> np.ndarray:
        y = np.zeros((self.params.batch, self.n, self.p))
        on = self.guided[self._rows]
        if not on.any() or not (self.guiding() or self.lp.guide_anchor > 0.0):
            return y  # past the guidance phase with no anchor no loss reads them: zeros, not half the run's CPU
        if self.lp.guide_target == "state":
            y[on] = self.qstar.deviation(t, state.levels[on], self._slot[on])
        else:
            y[on] = self.belief_targets(state, t, on)
        return y

    def belief_targets(self, state: env.EnvState, t: int, on: np.ndarray) -> np.ndarray:
        """[R, n, p] for the rows `on`: each agent's potential values averaged over guide_samples states
        drawn from its own belief, houses and demands independently (as the planner takes them)."""
        q, D, L = self.qstar.problem.dims[:3]
        M, n, p = self.lp.guide_samples, self.n, self.p
        bel = state.belief[on][:, :, :q]  # [R, n, q, D, L]
        R = len(bel)
        u = rng.uniform(rng.derive(state.keys[on], S_GUIDE, t), 0, (n, M, q, D))  # [R, n, M, q, D]
        cdf = np.cumsum(bel, axis=-1)[:, :, None]  # [R, n, 1, q, D, L]
        levels = np.zeros((R, n, M, p, D), dtype=np.int64)
        levels[..., :q, :] = np.minimum((u[..., None] >= cdf[..., :-1]).sum(-1), L - 1)
        run = np.repeat(self._slot[on], n * M)
        agent = np.tile(np.repeat(np.arange(n), M), R)
        vals = self.qstar.agent_deviation(t, levels.reshape(R * n * M, p, D), run, agent)
        return vals.reshape(R, n, M, p).mean(axis=2)

    def loss(self, batch: Batch) -> torch.Tensor:
        if self.qstar is None:
            return self.td_loss(batch).sum()
        if self.guiding():  # runs beyond the budget (mask 0) take the TD loss meanwhile
            q_all = self.online(batch.obs)
            return (self._mask * self.guide_loss(q_all, batch) + (1 - self._mask) * self.td_loss(batch)).sum()
        td = self.td_loss(batch)
        if self.lp.guide_anchor == 0.0:
            return td.sum()
        return (td + self.lp.guide_anchor * self._mask * self.guide_loss(self.online(batch.obs), batch)).sum()

    def td_loss(self, batch: Batch) -> torch.Tensor:
        """[G] each network's TD loss on its own training reward (the paper's, core/learning/algorithms/paper.py)."""
        q_all, v_next = self.td_target(batch)
        q = q_all.gather(-1, batch.act[..., None]).squeeze(-1)
        return self.td_error(q, batch.rew + self.gamma * v_next).mean(dim=1)

    def guide_loss(self, q_all: torch.Tensor, batch: Batch) -> torch.Tensor:
        """[G] each network's squared error against the potential's values of every house, not only the one
        taken ("centered": of the differences between its houses only)."""
        d = q_all - batch.extra[..., :self.p]  # the guidance's columns come first (guided_qmix.py keeps more)
        if self.lp.guide_loss == "centered":
            d = d - d.mean(dim=-1, keepdim=True)
        return (d**2).mean(dim=(1, 2))
