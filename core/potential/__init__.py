"""What a team could reach: the exact centralised full-information optimum by backward induction
(`exact`), the look-ahead heuristic beyond the solver's budget (`heuristic`, always labelled so) and
how often the optimum shares a house (`sharing`).

May import core.model, core.spec and core.stats; never learning, evaluation or experiments."""
