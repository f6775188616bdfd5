"""Request models of scenarios, teams, learner parameters, training configs and evaluation
protocols, generated from the core's bounds (schemas/bounds.py): one field per spec field,
its type, range and choices from the Bound the core validator checks, so no range or choice
list is written twice.

Every field is optional: omitted fields take the preset's value (when the body names a
preset) or the core default. The core validates again after merging, for cross-field rules
(auxiliary < houses, sudden_event <= horizon, horizon "finite" needs the clock input, ...),
and its `SpecError`s come back as 422 naming the field.
"""

from __future__ import annotations

import dataclasses
from typing import Annotated, Any, Literal

from pydantic import Field, create_model

from core.evaluation.evaluate import EvalConfig
from core.learning.config import LearnerParams
from core.spec.bounds import Bound
from core.spec.presets import PRESETS
from core.spec.specs import AgentSpec, CommParams, ObservationParams, ScenarioSpec, TeamSpec, TransitionParams

from .bounds import BOUNDS, MAX_EPISODES
from .common import Bool, FloatIn, IntIn, NamedChoice, PresetName, Seed, Strict

MAX_TRIALS = int(BOUNDS["evaluation"]["trials"].hi)
# The presets the server knows, as one enum (every body that names one: train, study entries, sweep, search).
PresetChoice = NamedChoice("Preset", PRESETS)
UNBOUNDED: list[str] = []  # fields the core has no Bound for (tests/server/test_api_bounds.py wants none)
__all__ = ["MAX_EPISODES", "MAX_TRIALS", "AgentIn", "PresetChoice", "CommIn", "ConfigIn", "EvaluationIn", "LearnerIn",
           "ObservationIn", "ScenarioIn", "TeamIn", "TransitionIn", "field_type"]

# What a field means (its range is added from its Bound).
TEXT = {
    "agent": {"fire": "fire-fighting capability", "rescue": "rescue capability", "sensing": "sensing capability",
              "comm": "communication capability", "theta": "Eq. 7 inverse temperature; null = rational",
              "b_th": "belief reward threshold", "u": "uniform prior added to the predicted belief",
              "w": "partial-credit weight"},
    "learner": {"num_envs": "parallel episodes per run", "gamma": "null: the scenario's discount",
                "inputs": "network inputs besides the belief", "horizon": "'finite' needs 'clock' in inputs",
                "eps_restart": "guided: epsilon at the TD phase's start, annealed to eps_end (0: the paper's schedule)",
                "hysteretic_beta": "loss 'hysteretic': the weight of a TD error toward a lower target",
                "n_step": "steps of reward in each TD target (1: Eq. 4-5; shorter at the horizon's end)",
                "lr_schedule": "'linear': the step size lr x (1 - share of episodes done)",
                "updates_per_step": "gradient updates each time one is due (every train_every steps)",
                "mixer_embed": "qmix: the mixing network's width"},
    "evaluation": {"trials": "evaluation trials", "sudden_event": "step at which every fire jumps to the top level",
                   "deadline": "failure if not all demands are 0 by this step",
                   "auxiliary": "auxiliary houses start at the top level (default: if any)",
                   "heavy": "heavy initial demands (levels >= 3)"},
}


def field_type(b: Bound, description: str | None = None) -> Any:
    """The pydantic type of a Bound: its range in the JSON schema, the core's check behind it."""
    if b.kind == "int":
        t = IntIn(int(b.lo), None if b.hi is None else int(b.hi), description)
    elif b.kind == "float":
        t = FloatIn(b.lo, b.hi, lo_open=b.lo_open, description=description)
    elif b.kind == "choice":
        t = Annotated[Literal[b.choices], Field(description=description)]
    elif b.kind == "bool":
        t = Annotated[Bool, Field(description=description)]
    elif b.kind == "text":
        t = Annotated[str, Field(max_length=b.max_length, description=description)]
    elif b.kind == "list" and b.item is not None:
        t = Annotated[list[field_type(b.item)], Field(min_length=b.min_items, max_length=b.max_items,
                                                      description=description)]
    else:
        raise TypeError(f"no API type for {b}")
    return t | None if b.nullable else t


def _describe(section: str, name: str, b: Bound) -> str:
    what = TEXT.get(section, {}).get(name)
    rng = b.text() + (f", {b.hi_note}" if b.hi_note else "")
    return f"{what}; {rng}" if what else rng


def spec_model(name: str, cls, section: str, *, nested: dict[str, Any] | None = None, only=None,
               defaults: dict[str, Any] | None = None, doc: str | None = None):
    """A Strict model with one optional field per field of the core dataclass `cls` (those in `only`)."""
    nested, defaults, bounds = nested or {}, defaults or {}, BOUNDS[section]
    fields: dict[str, Any] = {}
    for f in dataclasses.fields(cls):
        if only is not None and f.name not in only:
            continue
        default = defaults.get(f.name)
        if f.name in nested:
            fields[f.name] = (nested[f.name], default)
        elif f.name in bounds:
            b = bounds[f.name]
            fields[f.name] = (field_type(b, _describe(section, f.name, b)), default)
        else:  # the core checks it with its own code: any JSON here, the core's 422 after merging
            UNBOUNDED.append(f"{section}.{f.name}")
            fields[f.name] = (Annotated[Any, Field(description="checked by the core")], default)
    return create_model(name, __base__=Strict, __doc__=doc or cls.__doc__, **fields)


AgentIn = spec_model("AgentIn", AgentSpec, "agent")
TeamIn = spec_model("TeamIn", TeamSpec, "team", nested={"agents": Annotated[
    list[AgentIn], Field(min_length=BOUNDS["team"]["agents"].min_items, max_length=BOUNDS["team"]["agents"].max_items,
                         description=BOUNDS["team"]["agents"].text())]})
TransitionIn = spec_model("TransitionIn", TransitionParams, "transition")
ObservationIn = spec_model("ObservationIn", ObservationParams, "observation")
CommIn = spec_model("CommIn", CommParams, "comm")
ScenarioIn = spec_model("ScenarioIn", ScenarioSpec, "scenario",
                        nested={"transition": TransitionIn, "observation": ObservationIn, "comm": CommIn})
LearnerIn = spec_model("LearnerIn", LearnerParams, "learner")


class ConfigIn(Strict):
    """A TrainConfig; with a preset, the fields given override the preset's."""

    scenario: ScenarioIn = None
    team: TeamIn = None
    episodes: field_type(BOUNDS["config"]["episodes"]) = None
    seed: Seed = None
    reward: field_type(BOUNDS["config"]["reward"]) = None
    learner: LearnerIn = None
    preset: PresetName | Literal[""] = None


# The protocol fields a request may set (baselines are the server's choice).
EvaluationIn = spec_model(
    "EvaluationIn", EvalConfig, "evaluation",
    only=("trials", "seed", "sudden_event", "deadline", "horizon", "auxiliary", "heavy"),
    defaults={"trials": 2000, "heavy": False},
    doc="An evaluation protocol; omitted fields take the scenario's values.")
