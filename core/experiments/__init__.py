"""Experiments over many configs: the one pipeline (`pipeline`: plan -> train stacked -> evaluate ->
summarise), configs from presets and overrides (`configs`), sweeps (`sweep`, `sweep_stats`) and the
design search (`search_space`, `search`).

May import core.evaluation and everything below it; never core.studies."""
