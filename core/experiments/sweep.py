"""Sweeps: one or two fields varied over listed values, every point x seed trained stacked and evaluated.

A sweep spec is plain data (the API body, `htlab sweep`'s flags):

    {"preset": "fig4-nh1" | "team": {...}, "scenario": {...}, "config": {...overrides},
     "vary": [{"field": "theta", "agents": [0] | "all", "values": [0.5, 1, 2, 5]}, ...],
     "seeds": 3, "seed": 0, "episodes": 500, "trials": 500, "reward": ..., "num_envs": ..., "name": ...}

`parse` checks it (every value against the field's Bound in core.spec.specs' tables, whose checks are
core/spec/bounds.py's; a bad value raises SpecError naming `vary[i].values[j]` and the range), and gives a
`SweepSpec`. One vary entry is a line of points; two make a grid (their product). Agent fields
(capabilities, theta, b_th, u, w) apply to the listed agents or all; scenario fields (horizon,
comm.channel, observation.base_accuracy, ...) to the scenario; `episodes` to training.

`plan(spec)` is a core.experiments.pipeline plan (make_plan: points x seeds, stacked where stack_key allows,
evaluated beside the baselines and the potential as every plan is); its `summary(results)`
(core/experiments/sweep_stats.py) gives per point the score, failure rate, completion step and potential
fraction with 95% intervals across seeds (core.stats), the baselines and the potential beside it,
an across-seed band of the learning curve, and the points laid out as a grid for heatmaps;
`chart_rows` flattens a summary into the rows of each chart's CSV.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, replace
from typing import Any

from core.evaluation.evaluate import EvalConfig
from core.experiments import pipeline, sweep_stats
from core.experiments.configs import build_config
from core.experiments.sweep_stats import CHARTS, CURVE_POINTS, chart_rows, curve_band, summarize, value_text  # noqa: F401
from core.learning.config import TrainConfig
from core.spec.bounds import Bound, SpecError, _int
from core.spec.specs import (
    AGENT_BOUNDS,
    AGENTS_MAX,
    COMM_BOUNDS,
    OBSERVATION_BOUNDS,
    SCENARIO_BOUNDS,
    TRANSITION_BOUNDS,
)

# The sweep's own ranges (the API schema reads them from here).
MAX_DIMS = 2  # one field, or two for a grid
MAX_VALUES = 16  # values per field
MAX_POINTS = 64  # points of a grid
MAX_SEEDS = 10  # as a study's seeds per variant
DEFAULT_SEEDS = 2
DEFAULT_TRIALS = 500
SWEEP_BOUNDS = {
    "vary": Bound("list", min_items=1, max_items=MAX_DIMS),
    "values": Bound("list", min_items=1, max_items=MAX_VALUES),
    "seeds": Bound("int", 1, MAX_SEEDS),
    "agents": Bound("list", min_items=1, max_items=AGENTS_MAX, item=Bound("int", 0, AGENTS_MAX - 1)),
}

AGENT_FIELDS: dict[str, Bound] = {k: b for k, b in AGENT_BOUNDS.items() if k != "name"}
# scenario fields by their dotted path in ScenarioSpec; `rescue` (a switch of the demands) and `name` are not varied
SCENARIO_FIELDS: dict[str, Bound] = {
    **{k: b for k, b in SCENARIO_BOUNDS.items() if k not in ("name", "rescue")},
    **{f"transition.{k}": b for k, b in TRANSITION_BOUNDS.items()},
    **{f"observation.{k}": b for k, b in OBSERVATION_BOUNDS.items()},
    **{f"comm.{k}": b for k, b in COMM_BOUNDS.items()},
}
CONFIG_FIELDS: dict[str, Bound] = {"episodes": Bound("int", 1, 1_000_000)}  # TrainConfig's own check
FIELDS: dict[str, Bound] = {**AGENT_FIELDS, **SCENARIO_FIELDS, **CONFIG_FIELDS}
SPEC_KEYS = ("preset", "config", "team", "scenario", "learner", "reward", "episodes", "seed", "num_envs", "seeds",
             "trials", "vary", "name")


def canonical(name: Any) -> str | None:
    """The field a name means ("scenario.horizon" and "horizon" are one field), or None."""
    if not isinstance(name, str):
        return None
    name = name.removeprefix("scenario.") if name.removeprefix("scenario.") in SCENARIO_FIELDS else name
    return name if name in FIELDS else None


@dataclass(frozen=True)
class Vary:
    field: str
    values: tuple
    agents: tuple[int, ...] | None = None  # agent fields: these agents (None: all); other fields: None

    @property
    def is_agent(self) -> bool:
        return self.field in AGENT_FIELDS

    @property
    def label(self) -> str:
        """The field as the charts name it: theta[0] (agent 0's theta), theta (every agent's), horizon."""
        return f"{self.field}[{','.join(map(str, self.agents))}]" if self.is_agent and self.agents else self.field

    def to_dict(self) -> dict:
        return {"field": self.field, "agents": list(self.agents) if self.agents else ("all" if self.is_agent else None),
                "values": list(self.values)}


@dataclass(frozen=True)
class Point:
    index: tuple[int, ...]  # position in the grid: (i,) or (i, j)
    values: tuple  # one per vary entry
    label: str
    config: TrainConfig  # of the first seed


@dataclass(frozen=True)
class SweepSpec:
    base: TrainConfig  # seed = the first seed
    vary: tuple[Vary, ...]
    seeds: int = DEFAULT_SEEDS
    trials: int = DEFAULT_TRIALS
    name: str = "sweep"

    @property
    def shape(self) -> tuple[int, ...]:
        return tuple(len(v.values) for v in self.vary)

    def points(self) -> list[Point]:
        out = []
        for index in itertools.product(*(range(n) for n in self.shape)):
            vals = tuple(v.values[i] for v, i in zip(self.vary, index, strict=True))
            cfg = self.base
            for v, x in zip(self.vary, vals, strict=True):
                cfg = apply(cfg, v, x)
            label = ", ".join(f"{v.label}={value_text(v.field, x)}" for v, x in zip(self.vary, vals, strict=True))
            out.append(Point(index, vals, label, cfg))
        return out

    @property
    def runs(self) -> int:
        return math.prod(self.shape) * self.seeds

    def to_dict(self) -> dict:
        """What parse() reads back to the same spec (a job stores it in its plan)."""
        return {"config": self.base.to_dict(), "vary": [v.to_dict() for v in self.vary], "seeds": self.seeds,
                "trials": self.trials, "name": self.name}


def apply(cfg: TrainConfig, v: Vary, x: Any) -> TrainConfig:
    """`cfg` with the field of `v` set to x (not validated)."""
    if v.is_agent:
        chosen = set(range(cfg.team.n)) if v.agents is None else set(v.agents)
        agents = tuple(replace(a, **{v.field: x}) if i in chosen else a for i, a in enumerate(cfg.team.agents))
        return replace(cfg, team=replace(cfg.team, agents=agents))
    if v.field in CONFIG_FIELDS:
        return replace(cfg, **{v.field: x})
    head, _, sub = v.field.partition(".")
    sc = cfg.scenario
    if sub:  # a nested parameter block (transition, observation, comm)
        return replace(cfg, scenario=replace(sc, **{head: replace(getattr(sc, head), **{sub: x})}))
    return replace(cfg, scenario=replace(sc, **{head: x}))


# ---------------------------------------------------------------------------------------------- parsing
def parse(spec: Any) -> SweepSpec:
    """A checked SweepSpec from plain data; a bad field raises SpecError naming it."""
    if not isinstance(spec, dict):
        raise SpecError("sweep", "must be an object")
    unknown = sorted(str(k) for k in spec if k not in SPEC_KEYS)
    if unknown:
        raise SpecError(unknown[0], f"unknown field; allowed: {', '.join(SPEC_KEYS)}")
    base = _base(spec)
    vary_in = spec.get("vary")
    lo, hi = SWEEP_BOUNDS["vary"].pair()
    if not isinstance(vary_in, list) or not lo <= len(vary_in) <= hi:
        raise SpecError("vary", f"must list {lo}..{hi} fields to vary (two make a grid)")
    vary = tuple(_vary(d, i, base) for i, d in enumerate(vary_in))
    if len(vary) == 2 and vary[0].field == vary[1].field and _overlap(vary[0], vary[1]):
        raise SpecError("vary[1].field", f"varies {vary[1].field} of the same agents as vary[0]")
    points = math.prod(len(v.values) for v in vary)
    if points > MAX_POINTS:
        raise SpecError("vary", f"the grid has {points} points; at most {MAX_POINTS}")
    seeds = SWEEP_BOUNDS["seeds"].check("seeds", spec.get("seeds", DEFAULT_SEEDS))
    trials = _int("trials", spec.get("trials", DEFAULT_TRIALS), 1, 100_000)
    name = spec.get("name") or "sweep"
    if not isinstance(name, str) or len(name) > 64:
        raise SpecError("name", "must be a string of at most 64 characters")
    out = SweepSpec(base, vary, seeds, trials, name)
    for p in out.points():  # cross-field rules (auxiliary < houses, sudden_event <= horizon, ...)
        try:
            p.config.validate()
            EvalConfig(trials=trials).validate(p.config.scenario)
        except SpecError as e:
            raise SpecError("vary", f"point {p.label}: {e.field}: {e.message}") from None
    return out


def _base(spec: dict) -> TrainConfig:
    config = dict(spec.get("config") or {})
    if not isinstance(spec.get("config", {}), dict):
        raise SpecError("config", "must be an object")
    for key in ("team", "scenario", "learner", "reward"):
        if spec.get(key) is not None:
            config[key] = spec[key]
    preset = spec.get("preset")
    if preset is None and not ("team" in config and "scenario" in config):
        raise SpecError("preset", "give a preset name, or a team and a scenario")
    return build_config(preset, config or None, episodes=spec.get("episodes"), seed=spec.get("seed"),
                        num_envs=spec.get("num_envs"))


def _vary(d: Any, i: int, base: TrainConfig) -> Vary:
    at = f"vary[{i}]"
    if not isinstance(d, dict):
        raise SpecError(at, "must be an object with field, values and (agent fields) agents")
    extra = sorted(str(k) for k in d if k not in ("field", "agents", "values"))
    if extra:
        raise SpecError(f"{at}.{extra[0]}", "unknown field; allowed: field, agents, values")
    field = canonical(d.get("field"))
    if field is None:
        raise SpecError(f"{at}.field", f"unknown field {d.get('field')!r}; allowed: {', '.join(FIELDS)}")
    bound = FIELDS[field]
    agents = _agents(d.get("agents"), f"{at}.agents", field, base.team.n)
    values = d.get("values")
    lo, hi = SWEEP_BOUNDS["values"].pair()
    if not isinstance(values, list | tuple) or not lo <= len(values) <= hi:
        raise SpecError(f"{at}.values", f"must list {lo}..{hi} values of {field}")
    out: list = []
    for j, x in enumerate(values):
        try:
            x = bound.check(f"{at}.values[{j}]", x)
        except SpecError as e:
            raise SpecError(e.field, f"{field} {e.message}") from None
        if x in out:
            raise SpecError(f"{at}.values[{j}]", f"{field} value {value_text(field, x)} is listed twice")
        out.append(x)
    v = Vary(field, tuple(out), agents)
    for j, x in enumerate(out):  # one value at a time against the base: a cross-field rule names its value
        try:
            apply(base, v, x).validate()
        except SpecError as e:
            raise SpecError(f"{at}.values[{j}]", f"{field}={value_text(field, x)}: {e.field}: {e.message}") from None
    return v


def _agents(a: Any, at: str, field: str, n: int) -> tuple[int, ...] | None:
    if field not in AGENT_FIELDS:
        if a is not None:
            raise SpecError(at, f"only agent fields take agents; {field} is not one")
        return None
    if a is None or a == "all":
        return None
    if not isinstance(a, list | tuple) or not a:
        raise SpecError(at, f"must be \"all\" or a list of agent indices in 0..{n - 1}")
    out = []
    for j, k in enumerate(a):
        try:
            k = _int(f"{at}[{j}]", k, 0, n - 1)
        except SpecError as e:
            raise SpecError(e.field, f"{e.message} (the team has {n} agents)") from None
        if k in out:
            raise SpecError(f"{at}[{j}]", f"agent {k} is listed twice")
        out.append(k)
    return tuple(sorted(out))


def _overlap(a: Vary, b: Vary) -> bool:
    return a.agents is None or b.agents is None or bool(set(a.agents) & set(b.agents))


# ---------------------------------------------------------------------------------------------- the plan
@dataclass(frozen=True)
class SweepPlan(pipeline.Plan):
    spec: SweepSpec | None = None
    points: tuple[Point, ...] = ()

    def summary(self, results: dict[str, dict]) -> dict:
        return sweep_stats.summarize(self, results)


def run_label(p: Point, seed: int) -> str:
    return f"{p.label}/s{seed}"


def plan(spec: SweepSpec) -> SweepPlan:
    """Every point x seed (seeds base.seed .. base.seed + seeds - 1, the same for every point), one plan."""
    points = spec.points()
    configs, labels, variants = [], [], []
    for p in points:
        for k in range(spec.seeds):
            s = spec.base.seed + k
            configs.append(replace(p.config, seed=s))
            labels.append(run_label(p, s))
            variants.append(p.label)
    base = pipeline.make_plan(spec.name, configs, EvalConfig(trials=spec.trials), labels=labels, variants=variants)
    return SweepPlan(base.name, base.groups, base.baselines, base.order, spec=spec, points=tuple(points))


__all__ = ["AGENT_FIELDS", "CHARTS", "FIELDS", "MAX_POINTS", "MAX_SEEDS", "MAX_VALUES", "SCENARIO_FIELDS",
           "SWEEP_BOUNDS", "Point", "SweepPlan", "SweepSpec", "Vary", "apply", "chart_rows", "canonical", "parse",
           "plan", "summarize"]
