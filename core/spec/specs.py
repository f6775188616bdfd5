"""Frozen, validated specs: what a scenario is and who is on the team.

Every field is checked on construction; a bad value raises `SpecError` naming
the field and its allowed range, so no one ever sees a traceback from numpy.
Specs round-trip through plain dicts (`to_dict` / `from_dict`), which is what
configs, checkpoints, the API and the database store.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any

# The checks and SpecError live in core/spec/bounds.py (with the bounds as data); imported from here as before.
from core.spec.bounds import NAME_MAX, Bound, SpecError, _choice, _float, _int, trace_bounds  # noqa: F401

CAPABILITY_MAX = 5
ATTRIBUTES = ("fire", "rescue", "sensing", "comm")
CHANNELS = ("all", "none", "ring")
OBSERVATION_MODELS = ("levels", "flames")
INITIAL_MODES = ("random", "heavy")
SYSTEM_REWARDS = ("completion", "negative_fire")
# Modelling choices the paper leaves open (docs/model.md, "Modelling variants"); the first is today's behaviour.
U_FORMS = ("additive", "mixture")  # (bbar + u) / (1 + L u), or e^-u bbar + (1 - e^-u) / L: u a forgetting rate
U_SCOPES = ("all", "news")  # the prior on every house each step, or only on houses the agent has news of
UNHEARD = ("absent", "last_known")  # agents not heard this step: absent, or at the house of their last header
CREDITS = ("linear", "per_level")  # Eq. 6's partial credit: per task done, or per severity level removed
MODEL_CHOICES = ("u_form", "u_scope", "unheard", "credit")  # the scenario fields holding them
AGENTS_MAX = 16
HOUSES_MAX = 32
HORIZON_MAX = 500

# ---------------------------------------------------------------------------- bounds as data
# The validators below check exactly these (Bound.check); server/api/schemas/ is generated from them.
UNIT = Bound("float", 0.0, 1.0)
NAME = Bound("text", max_length=NAME_MAX)
AGENT_BOUNDS = {
    **{a: Bound("int", 0, CAPABILITY_MAX) for a in ATTRIBUTES},
    "theta": Bound("float", 0.0, 1e6, nullable=True),
    "b_th": Bound("float", 0.0, 1.0, lo_open=True),
    "u": Bound("float", 0.0, 100.0),
    "w": UNIT,
    "name": NAME,
}
TEAM_BOUNDS = {"agents": Bound("list", min_items=1, max_items=AGENTS_MAX), "name": NAME}
TRANSITION_BOUNDS = {  # in the order the validator checks them
    **{k: UNIT for k in ("spread_neighbour", "spread_alone", "effect_neighbour", "effect_alone", "rescue_effect",
                         "fire_hindrance")},
    "level_exponent": Bound("float", 0.0, 4.0),
    "extinguish_capability": Bound("int", 1, 200, nullable=True),
}
OBSERVATION_BOUNDS = {"model": Bound("choice", choices=OBSERVATION_MODELS), "base_accuracy": UNIT,
                      "accuracy_slope": UNIT, "floor": Bound("float", 0.0, 0.5)}
COMM_BOUNDS = {"channel": Bound("choice", choices=CHANNELS), "base_reliability": UNIT, "reliability_slope": UNIT,
               "corrupt_share": UNIT}
SCENARIO_BOUNDS = {
    "houses": Bound("int", 1, HOUSES_MAX),
    "auxiliary": Bound("int", 0, HOUSES_MAX - 1, hi_note="at most houses - 1"),
    "levels": Bound("int", 2, 10),
    "rescue": Bound("bool"),
    "horizon": Bound("int", 1, HORIZON_MAX),
    "discount": UNIT,
    "initial": Bound("choice", choices=INITIAL_MODES),
    "sudden_event": Bound("int", 1, HORIZON_MAX, nullable=True, hi_note="at most horizon"),
    "deadline": Bound("int", 1, HORIZON_MAX, nullable=True, hi_note="at most horizon"),
    "system_reward": Bound("choice", choices=SYSTEM_REWARDS),
    "system_w": UNIT,
    "name": NAME,
    "u_form": Bound("choice", choices=U_FORMS),
    "u_scope": Bound("choice", choices=U_SCOPES),
    "unheard": Bound("choice", choices=UNHEARD),
    "credit": Bound("choice", choices=CREDITS),
}
BOUNDS = {"agent": AGENT_BOUNDS, "team": TEAM_BOUNDS, "scenario": SCENARIO_BOUNDS,
          "transition": TRANSITION_BOUNDS, "observation": OBSERVATION_BOUNDS, "comm": COMM_BOUNDS}


@dataclass(frozen=True)
class AgentSpec:
    """One agent: integer capabilities 0..5 and its decision model.

    theta: noisy-rational inverse temperature of Eq. 7 (None = rational, argmax).
    b_th: belief reward threshold, a task counts as done when P(level 0) >= b_th.
    u: uniform prior added to the predicted belief before evidence (Sec. III-B3); its form and
       scope are the scenario's `u_form` / `u_scope` (for "mixture", a forgetting rate per step).
    w: partial-credit weight of the belief reward (Eq. 6).
    """

    fire: int = 2
    rescue: int = 2
    sensing: int = 2
    comm: int = 2
    theta: float | None = None
    b_th: float = 0.9
    u: float = 0.0
    w: float = 0.4
    name: str = ""

    def validate(self, prefix: str = "agent") -> AgentSpec:
        B = AGENT_BOUNDS
        vals = {a: B[a].check(f"{prefix}.{a}", getattr(self, a)) for a in ATTRIBUTES}
        theta = B["theta"].check(f"{prefix}.theta", self.theta)
        b_th = B["b_th"].check(f"{prefix}.b_th", self.b_th)
        u = B["u"].check(f"{prefix}.u", self.u)
        w = B["w"].check(f"{prefix}.w", self.w)
        if not isinstance(self.name, str) or len(self.name) > B["name"].max_length:
            raise SpecError(f"{prefix}.name", f"must be {B['name'].text()}")
        return AgentSpec(**vals, theta=theta, b_th=b_th, u=u, w=w, name=self.name)

    @property
    def capabilities(self) -> tuple[int, int, int, int]:
        return (self.fire, self.rescue, self.sensing, self.comm)

    @property
    def rational(self) -> bool:
        return self.theta is None


@dataclass(frozen=True)
class TeamSpec:
    agents: tuple[AgentSpec, ...]
    name: str = ""

    def validate(self, prefix: str = "team") -> TeamSpec:
        agents = tuple(self.agents) if isinstance(self.agents, list | tuple) else None
        lo, hi = TEAM_BOUNDS["agents"].pair()
        if not agents:
            raise SpecError(f"{prefix}.agents", f"must list {lo}..{hi} agents")
        if len(agents) > hi:
            raise SpecError(f"{prefix}.agents", f"must list {lo}..{hi} agents, got {len(agents)}")
        out = []
        for i, a in enumerate(agents):
            if isinstance(a, dict):
                a = agent_from_dict(a, f"{prefix}.agents[{i}]")
            if not isinstance(a, AgentSpec):
                raise SpecError(f"{prefix}.agents[{i}]", "must be an agent object")
            out.append(a.validate(f"{prefix}.agents[{i}]"))
        return TeamSpec(tuple(out), name=str(self.name))

    @property
    def n(self) -> int:
        return len(self.agents)

    def mean_capabilities(self) -> dict[str, float]:
        return {a: sum(getattr(x, a) for x in self.agents) / self.n for a in ATTRIBUTES}

    @property
    def homogeneous(self) -> bool:
        return len({(a.capabilities, a.theta, a.b_th, a.u, a.w) for a in self.agents}) == 1


@dataclass(frozen=True)
class TransitionParams:
    """The parameterised transition family (docs/model.md, "Transition").

    No capability at a house: fire grows one level with `spread_neighbour` when
    a neighbour burns, else with `spread_alone` (a house at 0 with no burning
    neighbour stays 0). With joint capability k > 0 at level l: it drops one
    level with 1 - (1 - q)^(k / l^level_exponent), q = `effect_neighbour` or
    `effect_alone`; k >= `extinguish_capability` puts it to 0 at once.
    Rescue never grows; it drops like fire with `rescue_effect`, scaled down by
    (1 - `fire_hindrance` * fire_level / max_level).
    """

    spread_neighbour: float = 0.8
    spread_alone: float = 0.4
    effect_neighbour: float = 0.3
    effect_alone: float = 0.5
    level_exponent: float = 1.0
    extinguish_capability: int | None = None
    rescue_effect: float = 0.5
    fire_hindrance: float = 0.5

    def validate(self, prefix: str = "scenario.transition") -> TransitionParams:
        f = {k: b.check(f"{prefix}.{k}", getattr(self, k)) for k, b in TRANSITION_BOUNDS.items()}
        return TransitionParams(**f)


@dataclass(frozen=True)
class ObservationParams:
    """Sensing: an agent reads the true level with accuracy(s) = base + slope * s,
    otherwise a neighbouring wrong level (l - 1 or l + 1, evenly; reflected at the ends).
    `model="flames"` is MADP's FireFighting observation: Flames with 0.2/0.5/0.8.
    `floor` > 0: every outcome gets at least that probability, max(O, floor) renormalised per row."""

    model: str = "levels"
    base_accuracy: float = 0.5
    accuracy_slope: float = 0.09
    floor: float = 0.0

    def validate(self, prefix: str = "scenario.observation") -> ObservationParams:
        B = OBSERVATION_BOUNDS
        model = B["model"].check(f"{prefix}.model", self.model)
        base = B["base_accuracy"].check(f"{prefix}.base_accuracy", self.base_accuracy)
        slope = B["accuracy_slope"].check(f"{prefix}.accuracy_slope", self.accuracy_slope)
        if base + slope * CAPABILITY_MAX > 1.0 + 1e-12:
            raise SpecError(f"{prefix}.accuracy_slope", "base_accuracy + 5 * accuracy_slope must be <= 1")
        floor = B["floor"].check(f"{prefix}.floor", self.floor)
        return ObservationParams(model, base, slope, floor)


@dataclass(frozen=True)
class CommParams:
    """Comm channel: a message from a sender with comm c arrives intact with
    reliability(c) = base + slope * c; otherwise it is corrupted (its observation
    replaced by a uniformly random one) with `corrupt_share`, else lost."""

    channel: str = "all"
    base_reliability: float = 0.5
    reliability_slope: float = 0.09
    corrupt_share: float = 0.5

    def validate(self, prefix: str = "scenario.comm") -> CommParams:
        B = COMM_BOUNDS
        ch = B["channel"].check(f"{prefix}.channel", self.channel)
        base = B["base_reliability"].check(f"{prefix}.base_reliability", self.base_reliability)
        slope = B["reliability_slope"].check(f"{prefix}.reliability_slope", self.reliability_slope)
        if base + slope * CAPABILITY_MAX > 1.0 + 1e-12:
            raise SpecError(f"{prefix}.reliability_slope", "base_reliability + 5 * reliability_slope must be <= 1")
        share = B["corrupt_share"].check(f"{prefix}.corrupt_share", self.corrupt_share)
        return CommParams(ch, base, slope, share)


@dataclass(frozen=True)
class ScenarioSpec:
    """Houses on a line (neighbours h-1, h+1), demands, horizon and events.

    The last `auxiliary` of the `houses` are auxiliary tasks: held at 0 in
    training, started at the top level in evaluation (Sec. III-B1).
    `sudden_event`: step at which every fire jumps to the top level (evaluation).
    `deadline`: failure if not all demands are 0 by this step.
    `u_form`, `u_scope`, `unheard`, `credit`: modelling choices the paper leaves open; the first choice
    of each (`U_FORMS` ...) is the original model (docs/model.md, "Modelling variants").
    """

    houses: int = 3
    auxiliary: int = 0
    levels: int = 5
    rescue: bool = True
    horizon: int = 30
    discount: float = 0.95
    initial: str = "random"
    sudden_event: int | None = None
    deadline: int | None = None
    system_reward: str = "completion"
    system_w: float = 0.4  # partial credit of the system reward: "computed the same way" as the belief reward
    transition: TransitionParams = field(default_factory=TransitionParams)
    observation: ObservationParams = field(default_factory=ObservationParams)
    comm: CommParams = field(default_factory=CommParams)
    name: str = ""
    u_form: str = "additive"
    u_scope: str = "all"
    unheard: str = "absent"
    credit: str = "linear"

    def validate(self, prefix: str = "scenario") -> ScenarioSpec:
        B = SCENARIO_BOUNDS
        houses = B["houses"].check(f"{prefix}.houses", self.houses)
        aux = B["auxiliary"].check(f"{prefix}.auxiliary", self.auxiliary, hi=houses - 1)
        levels = B["levels"].check(f"{prefix}.levels", self.levels)
        if not isinstance(self.rescue, bool):
            raise SpecError(f"{prefix}.rescue", f"must be true or false, got {self.rescue!r}")
        horizon = B["horizon"].check(f"{prefix}.horizon", self.horizon)
        discount = B["discount"].check(f"{prefix}.discount", self.discount)
        initial = B["initial"].check(f"{prefix}.initial", self.initial)
        ev = B["sudden_event"].check(f"{prefix}.sudden_event", self.sudden_event, hi=horizon)
        dl = B["deadline"].check(f"{prefix}.deadline", self.deadline, hi=horizon)
        sysr = B["system_reward"].check(f"{prefix}.system_reward", self.system_reward)
        sysw = B["system_w"].check(f"{prefix}.system_w", self.system_w)
        tr = _sub(self.transition, TransitionParams, f"{prefix}.transition")
        ob = _sub(self.observation, ObservationParams, f"{prefix}.observation")
        cm = _sub(self.comm, CommParams, f"{prefix}.comm")
        if ob.model == "flames" and self.rescue:
            raise SpecError(f"{prefix}.observation.model", "'flames' observes fire only; set rescue to false")
        choices = {k: B[k].check(f"{prefix}.{k}", getattr(self, k)) for k in MODEL_CHOICES}
        return ScenarioSpec(
            houses, aux, levels, self.rescue, horizon, discount, initial, ev, dl, sysr, sysw,
            tr, ob, cm, str(self.name), **choices,
        )

    @property
    def demands(self) -> int:
        return 2 if self.rescue else 1

    @property
    def regular(self) -> int:
        return self.houses - self.auxiliary


def _sub(value, cls, prefix):
    if isinstance(value, dict):
        value = _from_dict(cls, value, prefix)
    if not isinstance(value, cls):
        raise SpecError(prefix, f"must be an object with fields {', '.join(_fields(cls))}")
    return value.validate(prefix)


def _fields(cls) -> list[str]:
    return [f.name for f in dataclasses.fields(cls)]


def _from_dict(cls, data: Any, prefix: str):
    if not isinstance(data, dict):
        raise SpecError(prefix, f"must be an object with fields {', '.join(_fields(cls))}")
    unknown = set(data) - set(_fields(cls))
    if unknown:
        first = sorted(map(str, unknown))[0]  # str: a non-string key must not make sorted() raise
        raise SpecError(f"{prefix}.{first}", f"unknown field; allowed: {', '.join(_fields(cls))}")
    missing = [f.name for f in dataclasses.fields(cls) if f.name not in data
               and f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING]
    if missing:
        raise SpecError(f"{prefix}.{missing[0]}", "is required")
    return cls(**data)


def agent_from_dict(data: Any, prefix: str = "agent") -> AgentSpec:
    return _from_dict(AgentSpec, data, prefix).validate(prefix)


def team_from_dict(data: Any, prefix: str = "team") -> TeamSpec:
    if isinstance(data, list):
        data = {"agents": data}
    team = _from_dict(TeamSpec, data, prefix)
    return team.validate(prefix)


def scenario_from_dict(data: Any, prefix: str = "scenario") -> ScenarioSpec:
    return _from_dict(ScenarioSpec, data, prefix).validate(prefix)


def to_dict(spec) -> dict:
    """Plain JSON-able dict of any spec (tuples become lists)."""
    return _plain(dataclasses.asdict(spec))


def _plain(x):
    if isinstance(x, dict):
        return {k: _plain(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_plain(v) for v in x]
    return x
