"""Frozen, validated specs: what a scenario is and who is on the team.

Every field is checked on construction; a bad value raises `SpecError` naming
the field and its allowed range, so no one ever sees a traceback from numpy.
Specs round-trip through plain dicts (`to_dict` / `from_dict`), which is what
configs, checkpoints, the API and the database store.
"""

from __future__ import annotations

import dataclasses
import math
import numbers
from dataclasses import dataclass, field
from typing import Any

CAPABILITY_MAX = 5
ATTRIBUTES = ("fire", "rescue", "sensing", "comm")
CHANNELS = ("all", "none", "ring")
OBSERVATION_MODELS = ("levels", "flames")
INITIAL_MODES = ("random", "heavy")
SYSTEM_REWARDS = ("completion", "negative_fire")


class SpecError(ValueError):
    """A spec field is out of range. `field` is its dotted name."""

    def __init__(self, field_name: str, message: str):
        self.field = field_name
        super().__init__(f"{field_name}: {message}")


def _int(name: str, value: Any, lo: int, hi: int | None = None) -> int:
    # numbers.Real, not int | float: numpy scalars (np.int64 from an array) are valid integers too.
    if isinstance(value, bool) or not isinstance(value, numbers.Real) or (
        not math.isfinite(value) or not float(value).is_integer()
    ):
        raise SpecError(name, f"must be an integer{_range(lo, hi)}, got {value!r}")
    value = int(value)
    if value < lo or (hi is not None and value > hi):
        raise SpecError(name, f"must be an integer{_range(lo, hi)}, got {value}")
    return value


def _float(name: str, value: Any, lo: float, hi: float | None = None, lo_open: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, numbers.Real) or not math.isfinite(value):
        raise SpecError(name, f"must be a finite number{_frange(lo, hi, lo_open)}, got {value!r}")
    value = float(value)
    if value < lo or (lo_open and value == lo) or (hi is not None and value > hi):
        raise SpecError(name, f"must be a number{_frange(lo, hi, lo_open)}, got {value}")
    return value


def _range(lo, hi) -> str:
    return f" in {lo}..{hi}" if hi is not None else f" >= {lo}"


def _frange(lo, hi, lo_open) -> str:
    if hi is None:
        return f" {'>' if lo_open else '>='} {lo}"
    return f" in {'(' if lo_open else '['}{lo}, {hi}]"


def _choice(name: str, value: Any, choices: tuple[str, ...]) -> str:
    if value not in choices:
        raise SpecError(name, f"must be one of {', '.join(choices)}, got {value!r}")
    return value


@dataclass(frozen=True)
class AgentSpec:
    """One agent: integer capabilities 0..5 and its decision model.

    theta: noisy-rational inverse temperature of Eq. 7 (None = rational, argmax).
    b_th: belief reward threshold, a task counts as done when P(level 0) >= b_th.
    u: uniform prior added to the predicted belief before evidence (Sec. III-B3).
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
        vals = {a: _int(f"{prefix}.{a}", getattr(self, a), 0, CAPABILITY_MAX) for a in ATTRIBUTES}
        theta = None if self.theta is None else _float(f"{prefix}.theta", self.theta, 0.0, 1e6)
        b_th = _float(f"{prefix}.b_th", self.b_th, 0.0, 1.0, lo_open=True)
        u = _float(f"{prefix}.u", self.u, 0.0, 100.0)
        w = _float(f"{prefix}.w", self.w, 0.0, 1.0)
        if not isinstance(self.name, str) or len(self.name) > 64:
            raise SpecError(f"{prefix}.name", "must be a string of at most 64 characters")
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
        if not agents:
            raise SpecError(f"{prefix}.agents", "must list 1..16 agents")
        if len(agents) > 16:
            raise SpecError(f"{prefix}.agents", f"must list 1..16 agents, got {len(agents)}")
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
        f = {
            k: _float(f"{prefix}.{k}", getattr(self, k), 0.0, 1.0)
            for k in (
                "spread_neighbour", "spread_alone", "effect_neighbour", "effect_alone",
                "rescue_effect", "fire_hindrance",
            )
        }
        f["level_exponent"] = _float(f"{prefix}.level_exponent", self.level_exponent, 0.0, 4.0)
        ext = self.extinguish_capability
        f["extinguish_capability"] = None if ext is None else _int(
            f"{prefix}.extinguish_capability", ext, 1, 200
        )
        return TransitionParams(**f)


@dataclass(frozen=True)
class ObservationParams:
    """Sensing: an agent reads the true level with accuracy(s) = base + slope * s,
    otherwise a neighbouring wrong level (l - 1 or l + 1, evenly; reflected at the ends).
    `model="flames"` is MADP's FireFighting observation: Flames with 0.2/0.5/0.8."""

    model: str = "levels"
    base_accuracy: float = 0.5
    accuracy_slope: float = 0.09

    def validate(self, prefix: str = "scenario.observation") -> ObservationParams:
        model = _choice(f"{prefix}.model", self.model, OBSERVATION_MODELS)
        base = _float(f"{prefix}.base_accuracy", self.base_accuracy, 0.0, 1.0)
        slope = _float(f"{prefix}.accuracy_slope", self.accuracy_slope, 0.0, 1.0)
        if base + slope * CAPABILITY_MAX > 1.0 + 1e-12:
            raise SpecError(f"{prefix}.accuracy_slope", "base_accuracy + 5 * accuracy_slope must be <= 1")
        return ObservationParams(model, base, slope)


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
        ch = _choice(f"{prefix}.channel", self.channel, CHANNELS)
        base = _float(f"{prefix}.base_reliability", self.base_reliability, 0.0, 1.0)
        slope = _float(f"{prefix}.reliability_slope", self.reliability_slope, 0.0, 1.0)
        if base + slope * CAPABILITY_MAX > 1.0 + 1e-12:
            raise SpecError(f"{prefix}.reliability_slope", "base_reliability + 5 * reliability_slope must be <= 1")
        share = _float(f"{prefix}.corrupt_share", self.corrupt_share, 0.0, 1.0)
        return CommParams(ch, base, slope, share)


@dataclass(frozen=True)
class ScenarioSpec:
    """Houses on a line (neighbours h-1, h+1), demands, horizon and events.

    The last `auxiliary` of the `houses` are auxiliary tasks: held at 0 in
    training, started at the top level in evaluation (Sec. III-B1).
    `sudden_event`: step at which every fire jumps to the top level (evaluation).
    `deadline`: failure if not all demands are 0 by this step.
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

    def validate(self, prefix: str = "scenario") -> ScenarioSpec:
        houses = _int(f"{prefix}.houses", self.houses, 1, 32)
        aux = _int(f"{prefix}.auxiliary", self.auxiliary, 0, houses - 1)
        levels = _int(f"{prefix}.levels", self.levels, 2, 10)
        if not isinstance(self.rescue, bool):
            raise SpecError(f"{prefix}.rescue", f"must be true or false, got {self.rescue!r}")
        horizon = _int(f"{prefix}.horizon", self.horizon, 1, 500)
        discount = _float(f"{prefix}.discount", self.discount, 0.0, 1.0)
        initial = _choice(f"{prefix}.initial", self.initial, INITIAL_MODES)
        ev = None if self.sudden_event is None else _int(f"{prefix}.sudden_event", self.sudden_event, 1, horizon)
        dl = None if self.deadline is None else _int(f"{prefix}.deadline", self.deadline, 1, horizon)
        sysr = _choice(f"{prefix}.system_reward", self.system_reward, SYSTEM_REWARDS)
        sysw = _float(f"{prefix}.system_w", self.system_w, 0.0, 1.0)
        tr = _sub(self.transition, TransitionParams, f"{prefix}.transition")
        ob = _sub(self.observation, ObservationParams, f"{prefix}.observation")
        cm = _sub(self.comm, CommParams, f"{prefix}.comm")
        if ob.model == "flames" and self.rescue:
            raise SpecError(f"{prefix}.observation.model", "'flames' observes fire only; set rescue to false")
        return ScenarioSpec(
            houses, aux, levels, self.rescue, horizon, discount, initial, ev, dl, sysr, sysw,
            tr, ob, cm, str(self.name),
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
