"""Run, curve, evaluation and comparison responses: RunBase -> RunPublic -> RunDetail."""

from __future__ import annotations

from typing import Any, Literal

from pydantic import BaseModel, Field

from storage import JobStatus as RunStatus  # runs share the jobs' statuses

from .common import Label, Strict, Tag

RUN_SORTS = ("id", "created_at", "updated_at", "preset", "label", "status", "seed", "score", "failure_rate",
             "final_score", "team", "scenario", "episodes")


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


class AgentBrief(BaseModel):
    fire: int
    rescue: int
    sensing: int
    comm: int
    theta: float | None = Field(description="null: rational (Eq. 7 with the best response)")


class TeamBrief(BaseModel):
    key: str = Field(description="f<fire>r<rescue>s<sensing>c<comm>[t<theta>] per agent, joined by '-': "
                                 "the `team` filter")
    name: str | None
    size: int
    text: str = Field(description="short form: '3 agents · F 1·3·2 · R 1·2·3'")
    agents: list[AgentBrief]


class ScenarioBrief(BaseModel):
    key: str = Field(description="<name or custom>:<houses>h:T<horizon>: the `scenario` filter (or its name)")
    name: str
    text: str = Field(description="short form: '3 houses · T 30'")
    houses: int
    auxiliary: int
    horizon: int
    initial: str
    sudden_event: int | None
    deadline: int | None
    rescue: bool
    levels: int
    channel: str


class ScoreBrief(BaseModel):
    eval_id: int | None
    score: float | None = Field(description="mean discounted system score over the evaluation trials")
    ci95: list[float | None] | None = Field(description="Student t 95% interval of that mean")
    failure_rate: float | None
    completion_step_mean: float | None
    trials: int | None
    potential_fraction: float | None = Field(None, description="(score - random) / (optimum - random) on the "
                                             "same trials: the share of the way to the potential (knows the state)")
    planner_fraction: float | None = Field(None, description="(score - random) / (planner - random) on the same "
                                           "trials: the share of the way to the planner (knows the model, decides "
                                           "from its own belief)")


class RunListItem(RunPublic):
    team: TeamBrief
    scenario: ScenarioBrief
    reward: str
    evaluation: ScoreBrief | None = Field(description="the latest evaluation's team result; null: not evaluated")


class RunsPublic(BaseModel):
    items: list[RunListItem]
    count: int = Field(description="runs matching the filters (all pages); the same as total")
    total: int = Field(description="runs matching the filters (all pages)")
    limit: int
    offset: int


class FacetCount(BaseModel):
    key: str
    count: int


class TeamFacet(FacetCount):
    text: str
    agents: list[AgentBrief]


class ScenarioFacet(FacetCount):
    name: str


class RunFacets(BaseModel):
    teams: list[TeamFacet]
    scenarios: list[ScenarioFacet]
    presets: list[FacetCount]
    tags: list[FacetCount]
    statuses: list[FacetCount]


class RunEdit(Strict):
    """The fields of a run its user owns; an absent field stays as it is."""

    tags: list[Tag] | None = Field(None, max_length=16, description="replaces the run's tags (at most 16)")
    label: Label | None = None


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
    completion_score: float | None = Field(None, description="the discounted score with system_w = 0 "
                                           "(completion only); null for evaluations stored before it was kept")


class RunIds(BaseModel):
    ids: list[int] = Field(description="the matching runs' ids, newest first")
    total: int = Field(ge=0, description="every run that matches")
    complete: bool = Field(description="ids holds every match (total <= limit)")


class EvaluationPublic(BaseModel):
    run_id: int
    eval_id: int
    job_id: int | None
    protocol: dict[str, Any]
    summary: dict[str, Any] = Field(description='{"team": stats, "baselines": {name: stats}, "potential": {...}, '
                                    '"planner": {...}}: every stats has potential_fraction and planner_fraction; '
                                    'baselines random, stay, worst, optimum (the potential: knows the state) and '
                                    'planner (knows the model, decides from its own belief; `planner` says '
                                    'its method, exact or heuristic); docs/api.md')
    code_version: str
    created_at: str
    trials: list[TrialRow]
    baseline_trials: dict[str, list[TrialRow]] = Field(description="per baseline (planner among them): its trials")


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
