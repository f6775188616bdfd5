"""The paper's learner, Algorithm 1: decentralised deep Q-learning on beliefs. Every agent learns alone
from its own memory: its Q on the action it took against its own reward plus the discounted max of its
own target network (Eq. 4, 5), the mean squared error per network, the networks' losses summed (each
network's gradient is its own). Options: Double DQN's target, the Huber loss (LearnerParams)."""

from __future__ import annotations

import torch

from core.learning.memory import Batch
from core.learning.trainer import Trainer


class PaperDQN(Trainer):
    algorithm = "paper"

    def loss(self, batch: Batch) -> torch.Tensor:
        q_all, v_next = self.td_target(batch)
        q = q_all.gather(-1, batch.act[..., None]).squeeze(-1)
        target = batch.rew + self.gamma * v_next
        return self.td_error(q, target).mean(dim=1).sum()  # the sum over networks keeps their gradients apart
