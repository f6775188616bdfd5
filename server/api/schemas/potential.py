"""The team's potential (GET/POST /api/potential): request body and response."""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import BaseModel, Field

from storage import JobKind

from ..limits import REQUEST_TRIALS
from .common import Bool, IntIn, Strict, Tag, forms
from .jobs import ConfigRunIn, PresetRunIn
from .specs import MAX_EPISODES, EvaluationIn

Share = Annotated[float, Field(ge=0.0, le=1.0)]
ByLevel = Annotated[list[Share | None], Field(
    description="index = a house's worst demand level: of the decisions where a house is at that level, the "
                "share with two or more agents there (null if no house was)")]


DEFAULT_TRIALS = 500  # trials when a body gives no `evaluation` (a request or a potential job alike)


class RequestEvaluationIn(EvaluationIn):
    """The protocol a request simulates: at most REQUEST_TRIALS trials; more, as a `potential` job."""

    trials: IntIn(1, REQUEST_TRIALS) = Field(
        DEFAULT_TRIALS, description=f"simulated in the request: at most {REQUEST_TRIALS} (a potential job takes more)")


class PotentialFields(Strict):
    """What POST /api/potential reads beside the team and scenario. It takes a potential job's body, or a
    train job's (training fields ignored), so the composer can send what it would launch."""

    kind: Literal[JobKind.potential, JobKind.train] | None = None
    tags: list[Tag] = Field(default_factory=list, max_length=16, description="ignored")
    checkpoint_every: IntIn(1, MAX_EPISODES) | None = Field(None, description="ignored")
    evaluation: RequestEvaluationIn | None = Field(None, description=f"the protocol (default {DEFAULT_TRIALS} trials)")
    heavy: Bool = Field(False, description="heavy initial demands; the same as evaluation.heavy")


class PotentialPresetCreate(PresetRunIn, PotentialFields):
    """A preset's team and scenario (`config` overrides them)."""


class PotentialConfigCreate(ConfigRunIn, PotentialFields):
    """A team and scenario given in full."""


# The body's two forms, as a train job's: the preset form when the body has "preset".
PotentialCreate = forms(("preset", PotentialPresetCreate), (None, PotentialConfigCreate))


class ScoreSummary(BaseModel):
    trials: int = Field(ge=1)
    mean: float = Field(description="mean discounted system score over the trials")
    std: float = Field(ge=0.0)
    ci95: list[float] = Field(min_length=2, max_length=2, description="Student t 95% interval of the mean")
    failure_rate: Share
    potential_fraction: float | None = Field(
        description="(mean - random mean) / (optimum mean - random mean) on the same trials")
    planner_fraction: float | None = Field(
        None, description="(mean - random mean) / (planner mean - random mean) on the same trials (null: no planner)")


class PlannerSummary(ScoreSummary):
    method: Literal["exact", "heuristic"] = Field(
        description="exact: QMDP on the optimum's Q-values; heuristic: the look-ahead from each agent's belief")
    knows: str = Field(description="what it decides from: the model, and each agent's own belief, never the state")


class StartPublic(BaseModel):
    value: float = Field(description="exact expected value from this start's b0")
    shared_first: Share | None = Field(description="share of first decisions with two or more agents at a house")
    shared_first_by_level: ByLevel


class PotentialPublic(BaseModel):
    """What a team could score with full information and central coordination."""

    preset: str | None
    scenario: str
    team: str
    houses: int = Field(ge=1)
    agents: int = Field(ge=1)
    method: Literal["exact", "heuristic"] = Field(
        description="exact: the centralised fully observable optimum, an upper bound on every policy of "
                    "the team; heuristic: a look-ahead policy on the true state, no bound")
    value: float = Field(description="exact: the optimum's expected value from b0; heuristic: its mean score")
    knows: str = Field("knows the state", description="what it decides from: the state (the planner, beside it, "
                                                      "knows the model and decides from each agent's own belief)")
    states: int = Field(ge=1, description="joint states (L^D per house in the state, to the number of houses)")
    joint_actions: int = Field(ge=1)
    seconds: float = Field(ge=0.0, description="wall time; exact: to solve; heuristic: to simulate")
    cpu_seconds: float | None = Field(None, ge=0.0, description="exact only: CPU time of the solve")
    cached: bool = Field(description="the exact solution was already solved in this process")
    horizon: int = Field(ge=1)
    start: Literal["random", "heavy"]
    trials: int = Field(ge=1, description="simulated trials (the sharing over an episode, the heuristic's value)")
    shared_first: Share | None = Field(description="first decisions with two or more agents at one house "
                                       "(exact over b0 for the exact method)")
    shared_first_by_level: ByLevel
    shared_episode: Share | None = Field(description="every decision of the simulated episodes")
    shared_episode_by_level: ByLevel
    starts: dict[Literal["random", "heavy"], StartPublic] | None = Field(
        None, description="exact only: value and first-decision sharing from each start")
    window: int | None = Field(None, ge=1, description="heuristic only: look-ahead steps")
    search: str | None = Field(None, description="heuristic only: exhaustive or coordinate ascent")
    note: str | None = None
    simulated: ScoreSummary = Field(description="the optimum (or heuristic) on the trials")
    planner: PlannerSummary = Field(description="the planner on the same trials: every agent alone, from its "
                                                "own belief, by QMDP on the optimum's Q-values")
    random: ScoreSummary = Field(description="random on the same trials")
