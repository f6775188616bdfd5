"""The HT Dec-POMDP itself, batched: the T / O / I tables of a scenario (`tables`, printed by
`table_views`), counter-based randomness (`rng`), the gymnax-style env (`env`: frozen params, pure
`step`), the belief update of Eq. 2 (`belief_predict`, `beliefs`, compiled in `kernels`), the rewards
(`rewards`), Eq. 7 and the baselines (`policies`), the plain loop reference every batched piece is
tested against (`reference`), a step as text (`render`) and the PettingZoo adapter (`pettingzoo_env`).

May import core.spec and core.stats; nothing that plans, learns or runs experiments."""
