"""What a team could reach: the exact centralised full-information optimum by backward induction
(`exact`), the exact value of a fixed policy by the same backups (`fixed`), the optimum's Q-values
per agent and house at true states (`qstar`), the look-ahead heuristic beyond the solver's budget
(`heuristic`, always labelled so), how often the optimum shares a house (`sharing`), and the planner:
each agent alone from its own belief, QMDP on the optimum's Q-values (`planner`; beyond the budget the
look-ahead from its belief, `planner_heuristic`, labelled heuristic).

May import core.model, core.spec and core.stats; never learning, evaluation or experiments."""
