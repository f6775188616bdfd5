"""One source of bounds: the core validators, the API models generated from them, the OpenAPI
document and GET /api/presets `limits` agree on every range and choice list."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import pytest
from pydantic import ValidationError

from core.evaluation.evaluate import EvalConfig
from core.learning.config import LearnerParams
from core.spec.bounds import Bound, SpecError, _choice, _float, _int, trace_bounds
from core.spec.specs import (
    BOUNDS,
    HORIZON_MAX,
    HOUSES_MAX,
    AgentSpec,
    CommParams,
    ObservationParams,
    ScenarioSpec,
    TransitionParams,
)
from server.api.schemas import bounds as api_bounds
from server.api.schemas import specs as api_specs

# section -> (core dataclass, how the core validates one, API model)
SECTIONS = {
    "agent": (AgentSpec, lambda x: x.validate(), api_specs.AgentIn),
    "transition": (TransitionParams, lambda x: x.validate(), api_specs.TransitionIn),
    "observation": (ObservationParams, lambda x: x.validate(), api_specs.ObservationIn),
    "comm": (CommParams, lambda x: x.validate(), api_specs.CommIn),
    "scenario": (ScenarioSpec, lambda x: x.validate(), api_specs.ScenarioIn),
    "learner": (LearnerParams, lambda x: x.validate(), api_specs.LearnerIn),
    "evaluation": (EvalConfig, lambda x: x.validate(ScenarioSpec(horizon=HORIZON_MAX)), api_specs.EvaluationIn),
}
# the widest scenario, so the fields bounded by houses or horizon reach their table bound
BASE = {"scenario": ScenarioSpec(houses=HOUSES_MAX, horizon=HORIZON_MAX),
        "observation": ObservationParams(base_accuracy=0.0, accuracy_slope=0.0),
        "comm": CommParams(base_reliability=0.0, reliability_slope=0.0)}
RANGE_WORDS = ("must be an integer", "must be a number", "must be a finite number", "must be one of")


def probes(b: Bound) -> list:
    if b.kind == "int":
        return [b.lo - 1, b.lo, b.hi, b.hi + 1, 1.5, "x", True]
    if b.kind == "float":
        lo = [b.lo] if not b.lo_open else [b.lo, b.lo + 1e-9]
        return [b.lo - 1e-6, *lo, b.hi, b.hi + 1e-6, math.inf, True]
    if b.kind == "choice":
        return [*b.choices, "nope", 3]
    return []


CASES = [(sec, name, v) for sec, (cls, _, _) in SECTIONS.items()
         for name, b in api_bounds.BOUNDS[sec].items() if name in {f.name for f in dataclasses.fields(cls)}
         for v in probes(b)]


@pytest.mark.parametrize("section,name,value", CASES)
def test_the_api_model_accepts_exactly_what_the_core_accepts(section, name, value):
    cls, validate, model = SECTIONS[section]
    base = BASE.get(section, cls())
    try:
        model.model_validate({name: value})
        api_ok = True
    except ValidationError:
        api_ok = False
    try:
        validate(dataclasses.replace(base, **{name: value}))
        core_ok = True
    except SpecError as e:
        core_ok = False
        if not e.message.startswith(RANGE_WORDS):  # a cross-field rule (base + 5 * slope <= 1): checked after merging
            assert api_ok, (section, name, value, e)
            return
    assert api_ok == core_ok, (section, name, value)


def test_every_request_field_has_a_core_bound():
    assert api_specs.UNBOUNDED == [], "give these a Bound in core (or a check trace_bounds can read)"


def test_the_openapi_document_carries_the_table(client):
    doc = client.get("/openapi.json").json()["components"]["schemas"]

    def prop(model: str, field: str) -> dict:
        p = doc[model]["properties"][field]
        return next((x for x in p.get("anyOf", [p]) if x.get("type") != "null"), p)

    for model, section in (("AgentIn", "agent"), ("ScenarioIn", "scenario"), ("LearnerIn", "learner"),
                           ("TransitionIn", "transition"), ("CommIn", "comm"), ("EvaluationIn", "evaluation")):
        for name, b in api_bounds.BOUNDS[section].items():
            if name not in doc[model]["properties"]:
                continue
            p = prop(model, name)
            if b.kind in ("int", "float"):
                assert p.get("minimum", p.get("exclusiveMinimum")) == b.lo and p["maximum"] == b.hi, (model, name)
                assert ("exclusiveMinimum" in p) == b.lo_open
            elif b.kind == "choice":
                assert tuple(p["enum"]) == b.choices, (model, name)
            elif b.kind == "list" and b.item is not None:
                assert p.get("minItems", 0) == (b.min_items or 0) and p.get("maxItems") == b.max_items
    # every field of the learner is in the request model, with its choices (the core adds them, the API follows)
    assert set(doc["LearnerIn"]["properties"]) == {f.name for f in dataclasses.fields(LearnerParams)}
    assert doc["TeamIn"]["properties"]["agents"]["maxItems"] == BOUNDS["team"]["agents"].max_items


def test_presets_limits_come_from_the_table(client):
    lim = client.get("/api/presets").json()["limits"]
    b = api_bounds.BOUNDS
    assert lim["capability"] == [0, b["agent"]["fire"].hi] and lim["agents"] == b["team"]["agents"].pair()
    assert lim["houses"] == b["scenario"]["houses"].pair() and lim["horizon"] == b["scenario"]["horizon"].pair()
    assert lim["trials"] == b["evaluation"]["trials"].pair() and lim["episodes"] == [1, api_bounds.MAX_EPISODES]
    assert lim["study_configs"][0] == 1 and lim["seeds"] == [1, api_bounds.MAX_STUDY_SEEDS]
    assert lim["bounds"]["learner"]["lr"] == {"kind": "float", "lo": 0.0, "hi": 1.0, "lo_open": True}
    assert set(lim["bounds"]) >= {"agent", "team", "scenario", "learner", "evaluation", "config"}


@dataclass(frozen=True)
class Toy:
    n: int = 3
    x: float = 0.5
    mode: str = "a"
    layers: tuple[int, ...] = (4,)
    tags: tuple[str, ...] = ()
    opt: int | None = None
    flag: bool = False
    note: str = ""

    def validate(self, prefix: str = "toy") -> Toy:
        _int(f"{prefix}.n", self.n, 1, 9)
        _float(f"{prefix}.x", self.x, 0.0, 2.0, lo_open=True)
        _choice(f"{prefix}.mode", self.mode, ("a", "b"))
        if not isinstance(self.layers, tuple | list) or not 2 <= len(self.layers) + 1 <= 4:
            raise SpecError(f"{prefix}.layers", "must list 1..3 sizes")
        for i, v in enumerate(self.layers):
            _int(f"{prefix}.layers[{i}]", v, 1, 64)
        for i, t in enumerate(self.tags):
            _choice(f"{prefix}.tags[{i}]", t, ("p", "q"))
        if self.opt is not None:
            _int(f"{prefix}.opt", self.opt, 0, 5)
        return self


def test_trace_bounds_reads_a_validator():
    t = trace_bounds(Toy, prefix="toy")
    assert t["n"] == Bound("int", 1, 9) and t["x"] == Bound("float", 0.0, 2.0, lo_open=True)
    assert t["mode"] == Bound("choice", choices=("a", "b"))
    assert t["layers"] == Bound("list", min_items=1, max_items=3, item=Bound("int", 1, 64))
    assert t["tags"] == Bound("list", min_items=0, max_items=None, item=Bound("choice", choices=("p", "q")))
    assert t["opt"] == Bound("int", 0, 5, nullable=True)
    assert t["flag"] == Bound("bool") and t["note"] == Bound("text")


def test_bound_check_keeps_the_core_messages():
    with pytest.raises(SpecError, match=r"^a\.b: must be an integer in 0\.\.5, got 7$"):
        Bound("int", 0, 5).check("a.b", 7)
    with pytest.raises(SpecError, match=r"^s\.aux: must be an integer in 0\.\.2, got 3$"):
        BOUNDS["scenario"]["auxiliary"].check("s.aux", 3, hi=2)
    assert Bound("int", 0, 5, nullable=True).check("f", None) is None


def test_spec_errors_pickle_with_their_field():
    import pickle

    e = pickle.loads(pickle.dumps(SpecError("config.episodes", "must be an integer in 1..5, got 9")))
    assert (e.field, e.message, str(e)) == ("config.episodes", "must be an integer in 1..5, got 9",
                                            "config.episodes: must be an integer in 1..5, got 9")
