"""The sweep job's request (kind "sweep") and the GET /api/sweeps/{job_id} response.

Every limit comes from core.experiments.sweep (fields, values per field, fields per sweep, seeds, agent indices);
a value's range is its field's Bound, checked by core.experiments.sweep.parse at submit time (a 422 naming
`vary[i].values[j]` and the range) since it depends on which field the entry varies.
"""

from __future__ import annotations

from typing import Annotated, Any, Literal

from pydantic import BaseModel, BeforeValidator, Field, WithJsonSchema, model_validator
from pydantic_core import PydanticCustomError

from core.experiments import sweep
from core.spec.bounds import SpecError, _int
from storage import JobKind

from .bounds import BOUNDS
from .common import IntIn, Label, Seed, Strict, Tag
from .specs import MAX_EPISODES, MAX_TRIALS, ConfigIn, LearnerIn, PresetChoice, ScenarioIn, TeamIn, field_type

FieldChoice = Literal[tuple(sweep.FIELDS)]
AgentIndex = IntIn(0, sweep.AGENTS_MAX - 1, "an agent's index in the team (0 = the first)")
AgentList = Annotated[list[AgentIndex], Field(min_length=1, max_length=sweep.AGENTS_MAX)]


def _value(v: Any):
    # one error naming the item (a union would report each branch); its range is the field's, checked by the core
    if v is None or isinstance(v, str) or (isinstance(v, int | float) and not isinstance(v, bool)):
        return v
    raise PydanticCustomError("value_type", "must be a number, a string or null, got {got}", {"got": repr(v)})


Value = Annotated[Any, BeforeValidator(_value),
                  WithJsonSchema({"anyOf": [{"type": "number"}, {"type": "string"}, {"type": "null"}]})]


def _field_text() -> str:
    parts = [f"{k} ({b.text()})" for k, b in sweep.FIELDS.items()]
    return "the field to vary: " + "; ".join(parts)


class VaryIn(Strict):
    """One varied field: its values, and for an agent field which agents take them."""

    field: FieldChoice = Field(description=_field_text())
    agents: Literal["all"] | AgentList | None = Field(
        None, description="agent fields only: \"all\" (the default) or the indices of the agents that take each value")
    values: list[Value] = Field(min_length=1, max_length=sweep.MAX_VALUES,
                                description="the values, each in the field's range; null means rational (theta) "
                                            "or off (sudden_event, deadline)")

    @model_validator(mode="before")
    @classmethod
    def _agents(cls, data):
        # the indices checked here, so a bad one is named vary[i].agents[j] (not by the union's branch)
        a = data.get("agents") if isinstance(data, dict) else None
        if isinstance(a, str) and a != "all":
            raise ValueError(f"agents: must be \"all\" or a list of agent indices, got {a!r}")
        if isinstance(a, list):
            for j, k in enumerate(a):
                try:
                    _int("", k, 0, sweep.AGENTS_MAX - 1)
                except SpecError as e:
                    raise ValueError(f"agents[{j}]: {e.message}") from None
        return data


class SweepJobCreate(Strict):
    """One or two fields varied over values x seeds from a base team and scenario: a preset's, or given as
    `team` and `scenario` (or inside `config`); at least one of these (core.experiments.sweep checks it,
    a 422 naming `preset`). `team`, `scenario` and `config` override the preset's."""

    kind: Literal[JobKind.sweep]
    preset: PresetChoice | None = Field(None, description="a preset name from GET /api/presets (teams)")
    team: TeamIn | None = Field(None, description="the team (overrides the preset's)")
    scenario: ScenarioIn | None = Field(None, description="the scenario (overrides the preset's)")
    config: ConfigIn | None = Field(None, description="a TrainConfig, or overrides of the preset's")
    learner: LearnerIn | None = None
    reward: field_type(BOUNDS["config"]["reward"]) | None = None
    vary: list[VaryIn] = Field(min_length=1, max_length=sweep.MAX_DIMS,
                               description="one field (a line of points) or two (a grid of their product)")
    seeds: IntIn(1, sweep.MAX_SEEDS) = Field(sweep.DEFAULT_SEEDS, description="seeds per point")
    seed: Seed | None = Field(None, description="the first seed (seeds are seed .. seed + seeds - 1)")
    episodes: IntIn(1, MAX_EPISODES) | None = Field(None, description="training episodes per run")
    trials: IntIn(1, MAX_TRIALS) = Field(sweep.DEFAULT_TRIALS, description="evaluation trials per run")
    num_envs: field_type(BOUNDS["learner"]["num_envs"]) | None = None
    name: Label | None = Field(None, description="a name for the sweep")
    tags: list[Tag] = Field(default_factory=list, max_length=16)
    checkpoint_every: IntIn(1, MAX_EPISODES) | None = None

    def spec(self) -> dict[str, Any]:
        """The core.experiments.sweep spec of this body (the job's fields, without tags and checkpointing)."""
        d = self.model_dump(exclude_none=True, exclude={"kind", "tags", "checkpoint_every", "vary"})
        d["vary"] = [v.model_dump(exclude_none=True, exclude={"values"}) | {"values": list(v.values)}
                     for v in self.vary]
        return d


class SweepPublic(BaseModel):
    job_id: int
    name: str
    status: str
    progress: float
    runs: int = Field(description="points x seeds")
    request: dict[str, Any]
    results: dict[str, Any] | None = Field(description="core.experiments.sweep's summary once the job succeeded")
