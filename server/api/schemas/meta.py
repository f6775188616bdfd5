"""Health, presets and study responses."""

from __future__ import annotations

from typing import Any

from pydantic import BaseModel, Field


class HealthPublic(BaseModel):
    status: str
    version: str
    schema_version: int
    jobs: dict[str, int]
    executor: dict[str, Any] | None


class LearnerBrief(BaseModel):
    name: str
    description: str
    default: bool = Field(description="the learner a config gets when it names none")
    learner: dict[str, Any] = Field(description="its fields")
    cost: float = Field(gt=0, description="CPU per training episode relative to the paper learner (measured by "
                                          "`htlab bench`; the composer's time estimate scales by it)")


class PresetsPublic(BaseModel):
    teams: list[dict[str, Any]]
    scenarios: list[dict[str, Any]]
    studies: list[dict[str, Any]]
    limits: dict[str, Any]
    learners: list[LearnerBrief] = Field(description="the named learners; a config names one by its "
                                                     "learner.algorithm (the others' fields start from it)")
    defaults: dict[str, Any]


class StudyBrief(BaseModel):
    job_id: int
    name: str
    quick: bool
    status: str
    progress: float
    has_results: bool
    created_at: str
    finished_at: str | None


class StudiesPublic(BaseModel):
    items: list[StudyBrief]
    count: int


class StudyPublic(BaseModel):
    job_id: int
    name: str
    quick: bool
    status: str
    progress: float
    results: dict[str, Any] | None
