"""Potential-guided DQN on beliefs: Algorithm 1's decentralised Q-learning with, in training only, a
second loss that pulls each agent's Q toward what the exact potential says of each of its houses.

Each agent still has its own Q-network on its own belief and its own inputs, its own memory and its
own Adam state, and acts alone on its own network; nothing of the potential reaches it in execution.
In training, beside each transition it stores, for every house a it could have gone to,

    y_a = Q*_t(s, (a, π*_{-i}(s)))                                   (core.potential.qstar)

the exact optimum's value of sending it to a while its teammates play their part of the optimum in
the TRUE state s. Its loss is the paper's TD loss on its own training reward (belief or system
reward: b_th and w shape it as in Algorithm 1) plus λ times the mean squared error of Q(x, ·)
against y over all houses. Regressing on true-state targets makes Q(x, a) learn E[y_a | x], the
potential's value of a under what the agent's inputs tell it of the state: the planner's values,
with the posterior the network learns in place of the planner's independence assumption. λ runs
from `guide_weight` to `guide_end` over the first `guide_fraction` of the episodes (LearnerParams).

The targets need the exact potential of the training view (auxiliary houses held at 0, no sudden
event, the scenario's start: core.potential.exact, within its budget). A run whose team is beyond
the budget trains on the TD loss alone (`guided` is False for it: `guidance()` says so)."""

from __future__ import annotations

import numpy as np
import torch

from core.learning.memory import Batch
from core.learning.trainer import Trainer
from core.model import env
from core.potential import exact
from core.potential.qstar import QStar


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

    def weight(self) -> float:
        lp = self.lp
        frac = self.progress / lp.guide_fraction if lp.guide_fraction > 0 else 1.0
        return lp.guide_weight + min(1.0, frac) * (lp.guide_end - lp.guide_weight)

    def extras(self, state: env.EnvState, t: int) -> np.ndarray:
        y = np.zeros((self.params.batch, self.n, self.p))
        on = self.guided[self._rows]
        if on.any():
            y[on] = self.qstar.deviation(t, state.levels[on], self._slot[on])
        return y

    def loss(self, batch: Batch) -> torch.Tensor:
        q_all, v_next = self.td_target(batch)
        q = q_all.gather(-1, batch.act[..., None]).squeeze(-1)
        td = self.td_error(q, batch.rew + self.gamma * v_next).mean(dim=1)  # [G]
        lam = self.weight()
        if lam == 0.0 or self.qstar is None:
            return td.sum()
        guide = ((q_all - batch.extra) ** 2).mean(dim=(1, 2))  # [G]: every house, not only the one taken
        return (td + lam * self._mask * guide).sum()
