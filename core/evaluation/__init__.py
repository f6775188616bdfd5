"""How a team is scored: N trials in one batched call beside the baselines and the potential, on
common random numbers (`evaluate`), and one trial step by step for the replay view (`replay`).

May import core.learning, core.potential, core.model, core.spec and core.stats; never experiments."""
