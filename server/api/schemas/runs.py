"""Run, curve, evaluation and comparison responses: RunBase -> RunPublic -> RunDetail."""

from __future__ import annotations

from typing import Any, Literal

from pydantic import BaseModel, Field

from storage import JobStatus as RunStatus  # runs share the jobs' statuses

RUN_SORTS = ("id", "created_at", "updated_at", "preset", "label", "status", "seed", "score", "failure_rate",
             "final_score")


class RunBase(BaseModel):
    label: str
    preset: str
    tags: list[str]
    seed: int


class RunPublic(RunBase):
    id: int
    job_id: int | None
    status: RunStatus
    episodes_done: int
    episodes_total: int
    progress: float
    code_version: str
    checkpoint_episode: int | None = Field(description="episode of the last checkpoint, if any")
    summary: dict[str, Any] = Field(description="score_last20, belief_last20; after evaluation mean_score, "
                                                "score_ci95, failure_rate, completion_step_mean, eval_id, ...")
    error: str | None
    created_at: str
    updated_at: str


class EvaluationBrief(BaseModel):
    eval_id: int
    job_id: int | None
    protocol: dict[str, Any]
    team: dict[str, Any]
    created_at: str


class RunDetail(RunPublic):
    config: dict[str, Any] = Field(description="the full TrainConfig: rerun it with POST /api/jobs")
    evaluations: list[EvaluationBrief]


class RunsPublic(BaseModel):
    items: list[RunPublic]
    count: int


class CurvePoint(BaseModel):
    episode: int
    system_score: float
    belief_reward: float
    agent_belief_rewards: list[float | None]
    epsilon: float
    system_score_mean: float
    system_score_std: float
    belief_reward_mean: float
    belief_reward_std: float


class CurvePublic(BaseModel):
    run_id: int
    status: RunStatus
    episodes_done: int
    episodes_total: int
    window: int
    after: int | None
    last_episode: int | None = Field(description="pass it back as ?after= to get only newer points")
    points: list[CurvePoint]


class TrialRow(BaseModel):
    trial: int
    score: float
    completion_step: int | None
    failed: bool


class EvaluationPublic(BaseModel):
    run_id: int
    eval_id: int
    job_id: int | None
    protocol: dict[str, Any]
    summary: dict[str, Any] = Field(description='{"team": stats, "baselines": {name: stats}}')
    code_version: str
    created_at: str
    trials: list[TrialRow]
    baseline_trials: dict[str, list[TrialRow]]


class CompareSeries(BaseModel):
    run_id: int
    label: str
    system_score: list[float | None]
    system_score_mean: list[float | None]
    system_score_std: list[float | None]
    belief_reward: list[float | None]
    belief_reward_mean: list[float | None]
    belief_reward_std: list[float | None]


class GroupCurve(BaseModel):
    raw_mean: list[float | None] = Field(description="the raw values, averaged over the group's runs")
    mean: list[float | None] = Field(description="one run: its rolling mean; several: the across-seed mean of "
                                                 "their rolling means")
    std: list[float | None] = Field(description="the band: one run, its rolling std; several, the across-seed "
                                                "sample std of their rolling means (0 where one run has a point)")
    n: list[int] = Field(description="runs with a point at that episode")


class MeanStat(BaseModel):
    mean: float | None
    std: float | None = Field(description="sample std")
    ci95: list[float] | None = Field(description="Student t 95% interval of the mean; null below 2 values")
    n: int


class RateStat(BaseModel):
    rate: float | None
    ci95: list[float] | None = Field(description="Wilson 95% interval")
    n: int


class GroupSummary(BaseModel):
    evaluated_runs: list[int] = Field(description="runs of the group with an evaluation (their latest is used)")
    trials: int = Field(description="trials pooled over those evaluations")
    score: MeanStat = Field(description="mean discounted system score of the pooled trials")
    failure: RateStat
    completion_step: MeanStat = Field(description="first completion step of the trials that completed")
    completed: float | None = Field(description="share of the pooled trials that completed")
    seed_score: MeanStat = Field(description="across the evaluated runs: the mean of their mean scores")
    training_score_last20: float | None = Field(description="the runs' score_last20, averaged")


class CompareGroup(BaseModel):
    key: str = Field(description="the same for configs that differ only in the seed")
    label: str
    run_ids: list[int]
    seeds: list[int]
    band: Literal["rolling_std", "across_seeds"]
    curves: dict[Literal["system_score", "belief_reward"], GroupCurve]
    summary: GroupSummary


class ComparePublic(BaseModel):
    window: int
    grouped: bool
    episode: list[int]
    series: list[CompareSeries]
    groups: list[CompareGroup] = Field(description="runs grouped as seeds of one design, with their statistics")
    runs: list[RunPublic]
    evaluations: dict[str, dict[str, Any] | None] = Field(description="run id -> latest evaluation summary")
