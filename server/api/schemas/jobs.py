"""Job request and response models: JobBase -> {Train,Evaluate,Study}JobCreate, JobPublic."""

from __future__ import annotations

from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field, model_validator

from core.spec.presets import PRESETS
from core.studies.catalog import STUDIES
from core.studies.variants import available as study_variants
from storage import JobKind, JobStatus

from .bounds import BOUNDS, MAX_STUDY_SEEDS
from .common import MAX_ID, Bool, IntIn, Label, Seed, Strict, Tag
from .search import SearchJobCreate
from .specs import MAX_EPISODES, MAX_TRIALS, ConfigIn, EvaluationIn, field_type
from .sweeps import SweepJobCreate

MAX_STUDY_CONFIGS = 64
# Names the server knows, as enums: the document lists exactly the presets and studies a job may name.
PresetChoice = Literal[tuple(PRESETS)]
StudyChoice = Literal[tuple(STUDIES)]
VariantChoice = Literal[tuple(study_variants())]


class TrainSpec(Strict):
    """A preset and/or a config, plus the common overrides."""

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
            raise ValueError("preset: give a preset name or a config")
        return self


class JobBase(Strict):
    kind: JobKind


class TrainJobCreate(TrainSpec):
    kind: Literal[JobKind.train]
    tags: list[Tag] = Field(default_factory=list, max_length=16)
    checkpoint_every: IntIn(1, MAX_EPISODES) | None = Field(None, description="episodes between checkpoints")
    evaluation: EvaluationIn | None = Field(None, description="evaluate the team once trained")


class EvaluateJobCreate(EvaluationIn):
    kind: Literal[JobKind.evaluate]
    run_id: IntIn(1, MAX_ID) = Field(description="a trained run")


class StudyConfig(TrainSpec):
    """One entry of a config-list study; entries with the same label are seeds of one variant."""


class StudyJobCreate(Strict):
    model_config = ConfigDict(extra="forbid", json_schema_extra={"oneOf": [{"required": ["study"]},
                                                                           {"required": ["configs"]}]})
    kind: Literal[JobKind.study]
    study: StudyChoice | None = Field(None, description="a study name from GET /api/presets (studies)")
    quick: Bool = Field(True, description="the reduced version (minutes) instead of the paper's counts")
    episodes: field_type(BOUNDS["config"]["episodes"]) | None = Field(
        None, description="override the study's episodes per run")
    seeds: IntIn(1, MAX_STUDY_SEEDS) | None = Field(None, description="override the study's seeds per variant")
    trials: IntIn(1, MAX_TRIALS) | None = Field(None, description="override the study's evaluation trials")
    variants: list[VariantChoice] | None = Field(None, max_length=len(study_variants()), description=(
        "a named study under these modelling variants as well (GET /api/presets: each study's "
        "modelling_variants): adds the robustness table, every claim's verdict under each"))
    configs: list[StudyConfig] | None = Field(None, min_length=1, max_length=MAX_STUDY_CONFIGS,
                                              description="a custom study: configs trained stacked where they can")
    evaluation: EvaluationIn | None = Field(None, description="protocol for a custom study (default 500 trials)")
    name: Label | None = Field(None, description="name of a custom study")
    tags: list[Tag] = Field(default_factory=list, max_length=16)
    checkpoint_every: IntIn(1, MAX_EPISODES) | None = None

    @model_validator(mode="after")
    def _source(self):
        if (self.study is None) == (self.configs is None):
            raise ValueError("study: give either a study name or a list of configs")
        return self


JobCreate = Annotated[TrainJobCreate | EvaluateJobCreate | StudyJobCreate | SweepJobCreate | SearchJobCreate,
                      Field(discriminator="kind")]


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
