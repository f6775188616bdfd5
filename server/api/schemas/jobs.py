"""Job request and response models: one named model per form of each kind's body, JobPublic.

The pattern every job kind follows, so a client generator (openapi-python-client) turns each body into a
class with typed fields: a kind is one Strict model with `kind: Literal[JobKind.X]`, or, when its body has
alternative sources, one model per form, each requiring its own fields (train: TrainPresetJobCreate with
`preset`, TrainConfigJobCreate with a full `config`; study: named, custom). JOB_FORMS lists them; the body
is their `oneOf`, told apart by `kind` and the key that picks a form. No `anyOf` of `required` lists
beside the properties (generators read that as an untyped body); a rule across fields that needs one
goes in the description and is checked by a validator or the core, a 422 naming the field.
"""

from __future__ import annotations

from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field, model_validator

from core.studies.catalog import STUDIES
from core.studies.variants import available as study_variants
from storage import KINDS, JobKind, JobStatus

from .bounds import BOUNDS, MAX_STUDY_SEEDS
from .common import MAX_ID, Bool, Form, IntIn, Label, NamedChoice, Seed, Strict, Tag, forms, forms_by
from .search import SearchJobCreate
from .specs import MAX_EPISODES, MAX_TRIALS, ConfigIn, EvaluationIn, PresetChoice, ScenarioIn, TeamIn, field_type
from .sweeps import SweepJobCreate

MAX_STUDY_CONFIGS = 64
# Names the server knows, as named enums: the document lists exactly the studies and variants a job may name.
StudyChoice = NamedChoice("Study", STUDIES)
VariantChoice = NamedChoice("ModellingVariant", study_variants())
PRESET_OR_CONFIG = "preset: give a preset name or a config"
STUDY_OR_CONFIGS = "study: give either a study name or a list of configs"


class RunOverrides(Strict):
    """The fields every run request may override, whatever it starts from."""

    episodes: field_type(BOUNDS["config"]["episodes"]) | None = None
    seed: Seed | None = None
    horizon: field_type(BOUNDS["scenario"]["horizon"]) | None = None
    reward: field_type(BOUNDS["config"]["reward"]) | None = None
    num_envs: field_type(BOUNDS["learner"]["num_envs"]) | None = Field(
        None, description="parallel episodes per training round")
    label: Label | None = None


class FullConfigIn(ConfigIn):
    """A TrainConfig without a preset: the scenario and the team are required."""

    scenario: ScenarioIn = Field(description="the scenario (required without a preset)")
    team: TeamIn = Field(description="the team (required without a preset)")

    @model_validator(mode="before")
    @classmethod
    def _required(cls, data):
        # the document says "required"; the 422 says why
        for key in ("scenario", "team"):
            if isinstance(data, dict) and key not in data:
                raise ValueError(f"{key}: required when no preset is given")
        return data


class PresetRunIn(RunOverrides):
    """A run from a preset; `config`'s fields override the preset's."""

    preset: PresetChoice = Field(description="a preset name from GET /api/presets (teams)")
    config: ConfigIn | None = Field(None, description="overrides of the preset's TrainConfig")


class ConfigRunIn(RunOverrides):
    """A run from a full config (no preset)."""

    config: FullConfigIn = Field(description="a full TrainConfig: scenario and team at least")

    @model_validator(mode="before")
    @classmethod
    def _source(cls, data):
        if isinstance(data, dict) and "config" not in data:
            raise ValueError(PRESET_OR_CONFIG)
        return data


# A run request of either form (a custom study's entry): the preset form when the body has "preset".
RunIn = forms(("preset", PresetRunIn), (None, ConfigRunIn))


class TrainSpec(Strict):
    """A preset and/or a config, plus the common overrides (POST /api/potential's body; a train job's is
    one of the two forms below)."""

    # the rule of _source below, in the document too
    model_config = ConfigDict(extra="forbid", json_schema_extra={"anyOf": [{"required": ["preset"]},
                                                                           {"required": ["config"]}]})

    preset: PresetChoice | None = Field(None, description="a preset name from GET /api/presets (teams)")
    config: ConfigIn | None = Field(None, description="a full TrainConfig, or overrides of the preset's")
    episodes: field_type(BOUNDS["config"]["episodes"]) | None = None
    seed: Seed | None = None
    horizon: field_type(BOUNDS["scenario"]["horizon"]) | None = None
    reward: field_type(BOUNDS["config"]["reward"]) | None = None
    num_envs: field_type(BOUNDS["learner"]["num_envs"]) | None = Field(
        None, description="parallel episodes per training round")
    label: Label | None = None

    @model_validator(mode="after")
    def _source(self):
        if self.preset is None and self.config is None:
            raise ValueError(PRESET_OR_CONFIG)
        return self


class TrainJobFields(Strict):
    kind: Literal[JobKind.train]
    tags: list[Tag] = Field(default_factory=list, max_length=16)
    checkpoint_every: IntIn(1, MAX_EPISODES) | None = Field(None, description="episodes between checkpoints")
    evaluation: EvaluationIn | None = Field(None, description="evaluate the team once trained")


class TrainPresetJobCreate(PresetRunIn, TrainJobFields):
    """Train a preset's team (kind "train" with "preset"); `config` overrides its fields."""


class TrainConfigJobCreate(ConfigRunIn, TrainJobFields):
    """Train a team given in full (kind "train" without "preset")."""


class EvaluateJobCreate(EvaluationIn):
    """Evaluate a trained run again under a protocol."""

    kind: Literal[JobKind.evaluate]
    run_id: IntIn(1, MAX_ID) = Field(description="a trained run")


class StudyJobFields(Strict):
    kind: Literal[JobKind.study]
    tags: list[Tag] = Field(default_factory=list, max_length=16)
    checkpoint_every: IntIn(1, MAX_EPISODES) | None = None


class StudyNamedJobCreate(StudyJobFields):
    """One of the paper's studies (kind "study" with "study"), optionally under modelling variants."""

    study: StudyChoice = Field(description="a study name from GET /api/presets (studies)")
    quick: Bool = Field(True, description="the reduced version (minutes) instead of the paper's counts")
    episodes: field_type(BOUNDS["config"]["episodes"]) | None = Field(
        None, description="override the study's episodes per run")
    seeds: IntIn(1, MAX_STUDY_SEEDS) | None = Field(None, description="override the study's seeds per variant")
    trials: IntIn(1, MAX_TRIALS) | None = Field(None, description="override the study's evaluation trials")
    variants: list[VariantChoice] | None = Field(None, max_length=len(study_variants()), description=(
        "a named study under these modelling variants as well (GET /api/presets: each study's "
        "modelling_variants): adds the robustness table, every claim's verdict under each"))

    @model_validator(mode="before")
    @classmethod
    def _one_source(cls, data):
        if isinstance(data, dict) and "configs" in data:
            raise ValueError(STUDY_OR_CONFIGS)
        return data


class StudyCustomJobCreate(StudyJobFields):
    """A custom study (kind "study" without "study"): configs trained stacked where they can, each
    entry a preset or a full config; entries with the same label are seeds of one variant."""

    configs: list[RunIn] = Field(min_length=1, max_length=MAX_STUDY_CONFIGS,
                                 description="the runs: each a preset (with overrides) or a full config")
    evaluation: EvaluationIn | None = Field(None, description="the protocol (default 500 trials)")
    name: Label | None = Field(None, description="name of the study")

    @model_validator(mode="before")
    @classmethod
    def _one_source(cls, data):
        if isinstance(data, dict) and "configs" not in data:
            raise ValueError(STUDY_OR_CONFIGS)
        return data


class PotentialJobFields(Strict):
    kind: Literal[JobKind.potential]
    tags: list[Tag] = Field(default_factory=list, max_length=16)
    evaluation: EvaluationIn | None = Field(None, description="the protocol (default 500 trials)")
    heavy: Bool = Field(False, description="heavy initial demands; the same as evaluation.heavy")


class PotentialPresetJobCreate(PresetRunIn, PotentialJobFields):
    """A preset's potential and planner score (kind "potential" with "preset"), beyond what POST
    /api/potential computes in a request; the job's `result` is that endpoint's answer."""


class PotentialConfigJobCreate(ConfigRunIn, PotentialJobFields):
    """The potential and planner score of a team given in full (kind "potential" without "preset")."""


# Each kind's forms, in order: the first whose key is in the body is its form (None: any body).
JOB_FORMS: dict[str, tuple[Form, ...]] = {
    JobKind.train.value: (("preset", TrainPresetJobCreate), (None, TrainConfigJobCreate)),
    JobKind.evaluate.value: ((None, EvaluateJobCreate),),
    JobKind.study.value: (("study", StudyNamedJobCreate), (None, StudyCustomJobCreate)),
    JobKind.sweep.value: ((None, SweepJobCreate),),
    JobKind.search.value: ((None, SearchJobCreate),),
    JobKind.potential.value: (("preset", PotentialPresetJobCreate), (None, PotentialConfigJobCreate)),
}
assert set(JOB_FORMS) == set(KINDS), "every job kind has its forms here"
JobCreate = forms_by("kind", JOB_FORMS)
JOB_MODELS: tuple[type[BaseModel], ...] = tuple(m for fs in JOB_FORMS.values() for _, m in fs)


class JobPublic(BaseModel):
    id: int
    kind: JobKind
    status: JobStatus
    progress: float = Field(description="fraction done, 0..1")
    phase: str | None = Field(description="training | evaluating | summarizing while running")
    episodes_done: int
    episodes_total: int
    elapsed: float | None = Field(description="seconds since the current attempt started (to the end if finished)")
    eta: float | None = Field(description="estimated seconds left, while running")
    run_id: int | None = Field(description="the job's run (train with one run, evaluate)")
    run_ids: list[int]
    result: dict[str, Any]
    error: str | None
    note: str | None = Field(description="the last requeue / recovery message")
    pid: int | None = Field(description="process running the job, while it runs")
    attempts: int
    cancel_requested: bool
    request: dict[str, Any]
    created_at: str
    started_at: str | None
    finished_at: str | None


class JobsPublic(BaseModel):
    items: list[JobPublic]
    count: int
