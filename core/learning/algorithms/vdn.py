"""VDN (Sunehag et al. 2018): centralised training, decentralised execution. A run's agents sample the
same joint transitions (their memories are in lockstep: they share the first agent's key), and the loss
is on the sum of their Q against the mean of their rewards plus the discounted sum of their targets'
maxima. Each agent still acts on its own network and its own inputs. Not the paper's learner."""

from __future__ import annotations

import numpy as np
import torch

from core.learning.memory import Batch
from core.learning.trainer import Trainer


class VDN(Trainer):
    algorithm = "vdn"

    def __init__(self, configs):
        super().__init__(configs)
        self.sample_keys = np.repeat(self.net_keys[::self.n], self.n)  # joint minibatches per run

    def loss(self, batch: Batch) -> torch.Tensor:
        K, n, bs = self.K, self.n, batch.obs.shape[1]
        q_all, v_next = self.td_target(batch)
        q = q_all.gather(-1, batch.act[..., None]).squeeze(-1).view(K, n, bs).sum(1)
        target = batch.rew.view(K, n, bs).mean(1) + self.gamma * v_next.view(K, n, bs).sum(1)
        return self.td_error(q, target).mean(dim=1).sum()  # the sum over runs keeps their gradients apart
