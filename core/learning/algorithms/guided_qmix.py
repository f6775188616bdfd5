"""Guidance, then QMIX: the guided learner's guidance phase (core/learning/algorithms/guided.py: for the first
`guide_fraction` of the episodes each agent's Q regressed toward the exact potential's values of its houses
at the true state, training only), then QMIX's TD phase (core/learning/algorithms/qmix.py: one loss per run on a
monotonic mixer of the agents' Q on the true state, against the mean of their training rewards) in place of
each agent's own TD loss, plus `guide_anchor` times the guidance loss. Everything else is the two learners':
the guided learner's phases, ε restart and target copy at the phase's end; QMIX's joint samples, mixers and
their checkpoints. Each agent acts alone on its own network, as in every learner.

Beside each transition it keeps the guidance's targets (p numbers per agent), then QMIX's s and s'. A run
beyond the exact potential's budget trains on QMIX's loss alone (`guidance()` says so)."""

from __future__ import annotations

import numpy as np
import torch

from core.learning.algorithms.guided import GuidedDQN
from core.learning.algorithms.qmix import QMIX
from core.learning.memory import Batch
from core.model import env


class GuidedQMIX(GuidedDQN, QMIX):
    algorithm = "guided_qmix"

    def __init__(self, configs):
        super().__init__(configs)  # GuidedDQN's columns first, then QMIX's (qmix.QMIX.state_at)
        self._run_mask = torch.from_numpy(self.guided.astype(np.float32))  # [K]

    def extras(self, state: env.EnvState, t: int) -> np.ndarray:
        return np.concatenate([GuidedDQN.extras(self, state, t), QMIX.extras(self, state, t)], axis=-1)

    def loss(self, batch: Batch) -> torch.Tensor:
        if self.qstar is None:
            return self.run_losses(batch).sum()
        if self.guiding():
            guide = (self._mask * self.guide_loss(self.online(batch.obs), batch)).sum()
            if self.guided.all():
                return guide
            return guide + ((1 - self._run_mask) * self.run_losses(batch)).sum()  # runs beyond the budget
        td = self.run_losses(batch).sum()
        if self.lp.guide_anchor == 0.0:
            return td
        return td + self.lp.guide_anchor * (self._mask * self.guide_loss(self.online(batch.obs), batch)).sum()
