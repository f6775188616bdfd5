"""The learners by name. Each algorithm is one module (core/learning/algorithms/paper.py: Algorithm 1, the
paper's; vdn.py; guided.py, potential-guided; qmix.py; guided_qmix.py, the last two in turn) subclassing
core.learning.trainer.Trainer, which holds what they share (the stacked runs, the episode loop, memories,
curves, checkpoints). `make_trainer` builds the one a stack of configs names (`LearnerParams.algorithm`)."""

from __future__ import annotations

from core.learning.algorithms.guided import GuidedDQN
from core.learning.algorithms.guided_qmix import GuidedQMIX
from core.learning.algorithms.paper import PaperDQN
from core.learning.algorithms.qmix import QMIX
from core.learning.algorithms.vdn import VDN
from core.learning.config import ALGORITHMS, TrainConfig
from core.learning.trainer import Trainer

TRAINERS: dict[str, type[Trainer]] = {"paper": PaperDQN, "vdn": VDN, "guided": GuidedDQN, "qmix": QMIX,
                                   "guided_qmix": GuidedQMIX}
assert tuple(sorted(TRAINERS)) == tuple(sorted(ALGORITHMS))


def make_trainer(configs: list[TrainConfig]) -> Trainer:
    """One Trainer over runs that stack (core.learning.config.stack_key: the same learner among them)."""
    if not configs:
        raise ValueError("configs: need at least one run")
    return TRAINERS[configs[0].learner.validate().algorithm](configs)
