"""What a team could reach: the exact centralised full-information optimum by backward induction
(`exact`), the exact value of a fixed policy by the same backups (`fixed`), the optimum's Q-values
per agent and house at true states (`qstar`), the look-ahead heuristic beyond the solver's budget
(`heuristic`, always labelled so) and how often the optimum shares a house (`sharing`).

May import core.model, core.spec and core.stats; never learning, evaluation or experiments."""
