"""How agents learn: the learner's documented config (`config`: LearnerParams, TrainConfig), the
stacked Q-networks and their Adam (`qnet`), decentralised deep Q-learning on beliefs, Algorithm 1
(`learner`), learning curves (`curves`) and checkpoints that resume exactly (`checkpoint`).

May import core.potential, core.model, core.spec and core.stats; never evaluation or experiments."""
