"""The space of a design search: team compositions under a stated budget (issue 14, item 2).

A composition is a multiset of n agent types, a type being the agent's capabilities
(fire, rescue, sensing, comm); agents that are permutations of each other are one
composition, written canonically as the sorted tuple of types. `SearchSpace.from_dict` reads
the request (every field but `team_size` and `budget` has a default, `DEFAULTS`), checking
each field with core.spec.bounds' checks so a bad value is one line naming the field and its range.

Budget: `mean` fixes the team's mean of an attribute (the paper's "mean capability 2": the
sum over agents is mean x n exactly); `cost` gives a cost per capability level of some
attributes and `total` the most a team may cost. A composition's `cost` is that cost, or
without a cost table the summed levels of the varied attributes.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Iterator
from dataclasses import dataclass, field, replace

from core.learning.config import REWARDS, LearnerParams, default_learner, learner_from_dict
from core.spec.bounds import Bound, SpecError, _choice
from core.spec.presets import DISASTER_RELIEF, get_preset
from core.spec.specs import (
    AGENTS_MAX,
    ATTRIBUTES,
    CAPABILITY_MAX,
    SCENARIO_BOUNDS,
    AgentSpec,
    ScenarioSpec,
    TeamSpec,
    scenario_from_dict,
)

Type = tuple[int, int, int, int]  # (fire, rescue, sensing, comm)
Comp = tuple[Type, ...]  # sorted
OBJECTIVES = ("score", "score_cost")
COUNT_CAP = 200_000  # compositions counted before a space is called "more than" that

# Every scalar field of a search request and its range (the API schema reads these).
SEARCH_BOUNDS = {
    "team_size": Bound("int", 1, AGENTS_MAX),
    "top": Bound("int", 1, 64),
    "random": Bound("int", 0, 32),
    "seeds": Bound("int", 1, 10),
    "episodes": Bound("int", 8, 100_000),
    "trials": Bound("int", 1, 100_000),
    "rungs": Bound("int", 1, 4),
    "eta": Bound("int", 2, 4),
    "enumerate_max": Bound("int", 1, 5_000),
    "samples": Bound("int", 1, 2_000),
    "potential_trials": Bound("int", 10, 10_000),
    "planner_trials": Bound("int", 10, 10_000),
    "seed": Bound("int", 0, 2**31 - 1),
    "objective": Bound("choice", choices=OBJECTIVES),
    "reward": Bound("choice", choices=REWARDS),
    "capability": Bound("int", 0, CAPABILITY_MAX),
    "mean": Bound("float", 0.0, float(CAPABILITY_MAX)),
    "level_cost": Bound("float", 0.0, 1e6),
    "total": Bound("float", 0.0, 1e9),
    "theta": Bound("float", 0.0, 1e6, nullable=True),
    "theta_agents": Bound("int", 0, AGENTS_MAX, nullable=True),
    "b_th": Bound("float", 0.0, 1.0, lo_open=True),
    "u": Bound("float", 0.0, 100.0),
    "w": Bound("float", 0.0, 1.0),
}
DEFAULTS = {"top": 4, "random": 2, "seeds": 3, "episodes": 3000, "trials": 1000, "rungs": 2, "eta": 2,
            "enumerate_max": 500, "samples": 200, "potential_trials": 200, "planner_trials": 300, "seed": 0,
            "objective": "score"}
DEFAULT_RANGES = {"fire": (0, CAPABILITY_MAX), "rescue": (0, CAPABILITY_MAX)}
DEFAULT_FIXED = {"sensing": 2, "comm": 2}
DECISION_DEFAULTS = {"theta": None, "theta_agents": None, "b_th": 0.9, "u": 0.0, "w": 0.4}
FIELDS = ("team_size", "ranges", "fixed", "budget", "decision", "scenario", "preset", "horizon", "reward", "learner",
          *DEFAULTS)


@dataclass(frozen=True)
class SearchSpace:
    team_size: int
    ranges: dict[str, tuple[int, int]]  # every attribute: (lo, hi); a fixed one has lo == hi
    mean: dict[str, float] = field(default_factory=dict)
    cost: dict[str, tuple[float, ...]] = field(default_factory=dict)  # per level 0..5
    total: float | None = None
    decision: dict = field(default_factory=lambda: dict(DECISION_DEFAULTS))
    scenario: ScenarioSpec = DISASTER_RELIEF
    reward: str = "belief"
    learner: LearnerParams = field(default_factory=default_learner)
    top: int = 4
    random: int = 2
    seeds: int = 3
    episodes: int = 3000
    trials: int = 1000
    rungs: int = 2
    eta: int = 2
    enumerate_max: int = 500
    samples: int = 200
    potential_trials: int = 200
    planner_trials: int = 300  # stage one's planner score: its mean over this many evaluation trials
    seed: int = 0
    objective: str = "score"
    preset: str | None = None

    # ------------------------------------------------------------------ reading a request
    @classmethod
    def from_dict(cls, d: dict) -> SearchSpace:
        if not isinstance(d, dict):
            raise SpecError("space", "must be an object")
        unknown = sorted(str(k) for k in d if k not in FIELDS)
        if unknown:
            raise SpecError(unknown[0], f"unknown field; allowed: {', '.join(FIELDS)}")
        B = SEARCH_BOUNDS
        if "team_size" not in d:
            raise SpecError("team_size", "is required")
        if "budget" not in d:
            raise SpecError("budget", "is required: {'mean': {...}} and/or {'cost': {...}, 'total': N}")
        n = B["team_size"].check("team_size", d["team_size"])
        kw = {k: B[k].check(k, d.get(k, v)) for k, v in DEFAULTS.items()}
        ranges = _ranges(d.get("ranges"), d.get("fixed"))
        mean, cost, total = _budget(d["budget"], ranges, n)
        scenario, reward, preset = _scenario(d)
        if "horizon" in d:
            scenario = replace(scenario, horizon=SCENARIO_BOUNDS["horizon"].check("horizon", d["horizon"])).validate()
        reward = B["reward"].check("reward", d.get("reward", reward))
        learner = learner_from_dict(d["learner"]) if "learner" in d else default_learner()
        space = cls(n, ranges, mean, cost, total, _decision(d.get("decision"), n), scenario, reward, learner,
                    preset=preset, **kw)
        if space.count(1) == 0:
            raise SpecError("budget", "no composition of the ranges satisfies it")
        return space

    def to_dict(self) -> dict:
        from core.spec.specs import to_dict

        budget: dict = {}
        if self.mean:
            budget["mean"] = dict(self.mean)
        if self.cost:
            budget["cost"] = {a: list(c) for a, c in self.cost.items()}
            budget["total"] = self.total
        out = {"team_size": self.team_size,
               "ranges": {a: list(r) for a, r in self.ranges.items() if r[0] != r[1]},
               "fixed": {a: r[0] for a, r in self.ranges.items() if r[0] == r[1]},
               "budget": budget, "decision": dict(self.decision), "scenario": to_dict(self.scenario),
               "reward": self.reward, "learner": to_dict(self.learner),
               **{k: getattr(self, k) for k in DEFAULTS}}
        return out

    # ------------------------------------------------------------------ the compositions
    @property
    def varied(self) -> tuple[str, ...]:
        return tuple(a for a in ATTRIBUTES if self.ranges[a][0] != self.ranges[a][1])

    @property
    def types(self) -> list[Type]:
        """Every agent type of the ranges, in lexicographic order."""
        return list(itertools.product(*(range(self.ranges[a][0], self.ranges[a][1] + 1) for a in ATTRIBUTES)))

    def type_cost(self, t: Type) -> float:
        if self.cost:
            return float(sum(self.cost[a][t[i]] for i, a in enumerate(ATTRIBUTES) if a in self.cost))
        return float(sum(t[ATTRIBUTES.index(a)] for a in self.varied))

    def cost_of(self, comp: Comp) -> float:
        return float(sum(self.type_cost(t) for t in comp))

    def targets(self) -> dict[int, int]:
        """{attribute index: the team's sum} of the mean budget."""
        return {ATTRIBUTES.index(a): round(m * self.team_size) for a, m in self.mean.items()}

    def admissible(self, comp: Comp) -> bool:
        """Budget, ranges and size: what `enumerate` yields (the test's brute force checks it per multiset)."""
        if len(comp) != self.team_size or any(not self._in_ranges(t) for t in comp):
            return False
        if any(sum(t[i] for t in comp) != s for i, s in self.targets().items()):
            return False
        return self.total is None or self.cost_of(comp) <= self.total + 1e-9

    def _in_ranges(self, t: Type) -> bool:
        return all(self.ranges[a][0] <= t[i] <= self.ranges[a][1] for i, a in enumerate(ATTRIBUTES))

    def enumerate(self) -> Iterator[Comp]:
        """Every admissible composition once (sorted tuples of types, nondecreasing type index), in
        lexicographic order; partial sums that can no longer meet the budget are cut early."""
        types, n = self.types, self.team_size
        targets = self.targets()
        lo = {i: self.ranges[ATTRIBUTES[i]][0] for i in targets}
        hi = {i: self.ranges[ATTRIBUTES[i]][1] for i in targets}
        costs = [self.type_cost(t) for t in types]
        cheapest = [min(costs[j:]) for j in range(len(types))]
        total = self.total

        def walk(start: int, left: int, sums: dict[int, int], spent: float, chosen: list[Type]):
            if left == 0:
                if all(sums[i] == s for i, s in targets.items()):
                    yield tuple(chosen)
                return
            for j in range(start, len(types)):
                t = types[j]
                new = {i: sums[i] + t[i] for i in targets}
                rest = left - 1
                # later types are >= t in lexicographic order only on the first attribute: bound by the ranges
                if any(new[i] + rest * lo[i] > s or new[i] + rest * hi[i] < s for i, s in targets.items()):
                    continue
                if total is not None and spent + costs[j] + rest * cheapest[j] > total + 1e-9:
                    continue
                chosen.append(t)
                yield from walk(j, rest, new, spent + costs[j], chosen)
                chosen.pop()

        yield from walk(0, n, {i: 0 for i in targets}, 0.0, [])

    def count(self, cap: int = COUNT_CAP) -> int:
        """Admissible compositions, counted up to `cap` (cap + 1 means "more than cap")."""
        return sum(1 for _ in itertools.islice(self.enumerate(), cap + 1))

    @property
    def free(self) -> int:
        """Compositions of the ranges ignoring the budget: C(types + n - 1, n)."""
        return math.comb(len(self.types) + self.team_size - 1, self.team_size)

    # ------------------------------------------------------------------ teams
    def team(self, comp: Comp) -> TeamSpec:
        """The team of a composition; theta goes to the first `theta_agents` agents of the sorted order
        (the lowest capabilities, as the paper's noisy agents), to all when it is None."""
        d = self.decision
        k = self.team_size if d["theta_agents"] is None else d["theta_agents"]
        agents = tuple(AgentSpec(*t, theta=d["theta"] if i < k else None, b_th=d["b_th"], u=d["u"], w=d["w"],
                                 name=f"a{i}") for i, t in enumerate(comp))
        return TeamSpec(agents, name=label(comp, self.varied)).validate()

    def rung_budgets(self) -> list[tuple[int, int]]:
        """(seeds, episodes) of each successive-halving rung: the last is (seeds, episodes); each earlier
        one halves (by eta) both, at least 1 seed and 8 episodes."""
        out = []
        for r in range(self.rungs):
            f = self.eta ** (self.rungs - 1 - r)
            out.append((max(1, math.ceil(self.seeds / f)), max(8, self.episodes // f)))
        return out


def label(comp: Comp, varied: tuple[str, ...] = ("fire", "rescue")) -> str:
    """'1-1 2-2 3-3': each agent's varied capabilities (fire-rescue...), agents in canonical order."""
    idx = [ATTRIBUTES.index(a) for a in varied] or list(range(len(ATTRIBUTES)))
    return " ".join("-".join(str(t[i]) for i in idx) for t in comp)


def canonical(agents) -> Comp:
    """The sorted tuple of types of any sequence of agents (dicts, AgentSpecs or type tuples)."""
    out = []
    for a in agents:
        if isinstance(a, dict):
            a = tuple(int(a.get(k, 2)) for k in ATTRIBUTES)
        elif isinstance(a, AgentSpec):
            a = a.capabilities
        out.append(tuple(int(x) for x in a))
    return tuple(sorted(out))


def _pair(name: str, v) -> tuple[int, int]:
    if not isinstance(v, list | tuple) or len(v) != 2:
        raise SpecError(name, f"must be [lo, hi] with integers in 0..{CAPABILITY_MAX}, got {v!r}")
    cap = SEARCH_BOUNDS["capability"]
    lo, hi = cap.check(f"{name}[0]", v[0]), cap.check(f"{name}[1]", v[1])
    if lo > hi:
        raise SpecError(name, f"lo must be at most hi, got [{lo}, {hi}]")
    return lo, hi


def _ranges(ranges, fixed) -> dict[str, tuple[int, int]]:
    given_r, given_f = ranges is not None, fixed is not None
    for name, v in (("ranges", ranges), ("fixed", fixed)):
        if v is not None and not isinstance(v, dict):
            raise SpecError(name, f"must be an object with keys among {', '.join(ATTRIBUTES)}")
        for k in v or {}:
            if k not in ATTRIBUTES:
                raise SpecError(f"{name}.{k}", f"unknown attribute; allowed: {', '.join(ATTRIBUTES)}")
    ranges = dict(ranges if given_r else {k: v for k, v in DEFAULT_RANGES.items() if k not in (fixed or {})})
    fixed = dict(fixed if given_f else {k: v for k, v in DEFAULT_FIXED.items() if k not in ranges})
    out = {}
    for a in ATTRIBUTES:
        if a in ranges and a in fixed:
            raise SpecError(f"fixed.{a}", "is also in ranges; give it in one of them")
        if a in ranges:
            out[a] = _pair(f"ranges.{a}", ranges[a])
        else:
            v = SEARCH_BOUNDS["capability"].check(f"fixed.{a}", fixed.get(a, 2))
            out[a] = (v, v)
    return out


def _budget(b, ranges, n) -> tuple[dict, dict, float | None]:
    if not isinstance(b, dict) or not b:
        raise SpecError("budget", "must be {'mean': {...}} and/or {'cost': {...}, 'total': N}")
    for k in b:
        if k not in ("mean", "cost", "total"):
            raise SpecError(f"budget.{k}", "unknown field; allowed: mean, cost, total")
    mean = {}
    for a, m in _attrs("budget.mean", b.get("mean")).items():
        m = SEARCH_BOUNDS["mean"].check(f"budget.mean.{a}", m)
        s = m * n
        if abs(s - round(s)) > 1e-9:
            raise SpecError(f"budget.mean.{a}", f"mean x team_size must be a whole number, got {m} x {n}")
        lo, hi = ranges[a]
        if not lo * n <= round(s) <= hi * n:
            raise SpecError("budget", f"mean.{a} = {m} is outside what ranges.{a} = [{lo}, {hi}] allows")
        mean[a] = m
    cost = {}
    for a, c in _attrs("budget.cost", b.get("cost")).items():
        if not isinstance(c, list | tuple) or len(c) != CAPABILITY_MAX + 1:
            raise SpecError(f"budget.cost.{a}", f"must list {CAPABILITY_MAX + 1} costs, one per level 0..5")
        cost[a] = tuple(SEARCH_BOUNDS["level_cost"].check(f"budget.cost.{a}[{i}]", x) for i, x in enumerate(c))
    if bool(cost) != ("total" in b):
        raise SpecError("budget.total" if cost else "budget.cost", "cost and total go together")
    total = SEARCH_BOUNDS["total"].check("budget.total", b["total"]) if cost else None
    if not mean and not cost:
        raise SpecError("budget", "give a mean or a cost with a total")
    return mean, cost, total


def _attrs(name: str, v) -> dict:
    if v is None:
        return {}
    if not isinstance(v, dict):
        raise SpecError(name, f"must be an object with keys among {', '.join(ATTRIBUTES)}")
    for k in v:
        if k not in ATTRIBUTES:
            raise SpecError(f"{name}.{k}", f"unknown attribute; allowed: {', '.join(ATTRIBUTES)}")
    return v


def _decision(d, n: int) -> dict:
    if d is None:
        return dict(DECISION_DEFAULTS)
    if not isinstance(d, dict):
        raise SpecError("decision", f"must be an object with fields {', '.join(DECISION_DEFAULTS)}")
    out = dict(DECISION_DEFAULTS)
    for k, v in d.items():
        if k not in DECISION_DEFAULTS:
            raise SpecError(f"decision.{k}", f"unknown field; allowed: {', '.join(DECISION_DEFAULTS)}")
        out[k] = SEARCH_BOUNDS[k].check(f"decision.{k}", v, hi=n if k == "theta_agents" else None)
    return out


def _scenario(d: dict) -> tuple[ScenarioSpec, str, str | None]:
    if "scenario" in d and "preset" in d:
        raise SpecError("preset", "give a preset or a scenario, not both")
    if "preset" in d:
        try:
            p = get_preset(d["preset"]) if isinstance(d["preset"], str) else None
        except KeyError:
            p = None
        if p is None:
            from core.spec.presets import PRESETS

            _choice("preset", d["preset"], tuple(PRESETS))
        return p.scenario, p.reward, p.name
    if "scenario" in d:
        return scenario_from_dict(d["scenario"], "scenario"), "belief", None
    return DISASTER_RELIEF, "belief", None


__all__ = ["Comp", "DEFAULTS", "SEARCH_BOUNDS", "SearchSpace", "Type", "canonical", "label"]
