"""A design search (POST /api/jobs kind "search", POST /api/searches/preview) and its results.

Every range is core.experiments.search_space.SEARCH_BOUNDS' (or the scenario's and learner's, via
schemas/specs.py), so the document states what the core checks; the cross-field rules (a budget
some composition satisfies, mean x team_size whole, lo <= hi) stay the core's and come back as a
422 naming the field.
"""

from __future__ import annotations

from typing import Annotated, Any, Literal

from pydantic import BaseModel, Field

from core.experiments.search_space import DEFAULTS, SEARCH_BOUNDS
from core.spec.specs import CAPABILITY_MAX
from storage import JobKind

from .bounds import BOUNDS
from .common import Strict, Tag
from .specs import LearnerIn, PresetChoice, ScenarioIn, field_type

B = SEARCH_BOUNDS
Capability = field_type(B["capability"])
Pair = Annotated[list[Capability], Field(min_length=2, max_length=2, description="[lo, hi], lo <= hi")]
Costs = Annotated[list[field_type(B["level_cost"])], Field(min_length=CAPABILITY_MAX + 1, max_length=CAPABILITY_MAX + 1,
                                                           description="the cost of each level 0..5")]


def _per_attribute(name: str, t, doc: str):
    from pydantic import create_model

    return create_model(name, __base__=Strict, __doc__=doc,
                        **{a: (t | None, None) for a in ("fire", "rescue", "sensing", "comm")})


RangesIn = _per_attribute("RangesIn", Pair, "Attributes varied, each over [lo, hi] (default fire and rescue "
                                            "[0, 5] unless fixed)")
FixedIn = _per_attribute("FixedIn", Capability, "Attributes held at one level for every agent (default "
                                                "sensing and comm 2 unless in ranges; any other: 2)")
MeanIn = _per_attribute("MeanIn", field_type(B["mean"]), "The team's mean of an attribute (its sum is mean x "
                                                         "team_size exactly)")
CostIn = _per_attribute("CostIn", Costs, "A cost per capability level; a team's cost sums over agents")


class BudgetIn(Strict):
    """A mean per attribute, and/or a cost table with the most a team may cost; at least one."""

    mean: MeanIn | None = None
    cost: CostIn | None = None
    total: field_type(B["total"]) | None = Field(None, description="the most a team may cost (with cost)")


class DecisionIn(Strict):
    """Decision-model fields of every agent (theta of the first theta_agents agents in sorted order)."""

    theta: field_type(B["theta"]) = Field(None, description="Eq. 7 inverse temperature; null: rational")
    theta_agents: field_type(B["theta_agents"]) = Field(
        None, description="how many agents (the lowest capabilities first) get theta; null: all")
    b_th: field_type(B["b_th"]) | None = None
    u: field_type(B["u"]) | None = None
    w: field_type(B["w"]) | None = None


def _opt(name: str, text: str):
    return field_type(B[name], f"{text} (default {DEFAULTS[name]})") | None


class SearchSpaceIn(Strict):
    """A design search's space: compositions of team_size agents within ranges, under a budget."""

    team_size: field_type(B["team_size"], "agents per team")
    budget: BudgetIn
    ranges: RangesIn | None = None
    fixed: FixedIn | None = None
    decision: DecisionIn | None = None
    preset: PresetChoice | None = Field(None, description="take the preset's scenario and reward (not with scenario)")
    scenario: ScenarioIn | None = Field(None, description="default: disaster-relief")
    horizon: field_type(BOUNDS["scenario"]["horizon"]) | None = Field(None, description="override the horizon")
    reward: field_type(B["reward"]) | None = Field(None, description="training reward (default the preset's, belief)")
    learner: LearnerIn | None = None
    objective: _opt("objective", "score: rank and halve by score; score_cost: candidates from the potential-vs-"
                                 "cost front, sampling multi-objective") = None
    top: _opt("top", "the best by potential trained") = None
    random: _opt("random", "others trained as a check") = None
    seeds: _opt("seeds", "seeds of the last rung") = None
    episodes: _opt("episodes", "episodes per run of the last rung") = None
    trials: _opt("trials", "evaluation trials per run") = None
    rungs: _opt("rungs", "successive-halving rungs") = None
    eta: _opt("eta", "halving factor") = None
    enumerate_max: _opt("enumerate_max", "more admissible compositions than this are sampled") = None
    samples: _opt("samples", "compositions sampled (Optuna) in a larger space") = None
    potential_trials: _opt("potential_trials", "simulated trials of a heuristic potential") = None
    planner_trials: _opt("planner_trials", "evaluation trials of stage one's planner score") = None
    seed: _opt("seed", "random candidates, sampler and training seeds") = None

    def space_dict(self) -> dict:
        """The request as core.experiments.search_space reads it (what was not given takes the core default)."""
        return self.model_dump(exclude_none=True, exclude={"kind", "tags"}) | (
            {"decision": self.decision.model_dump(exclude_unset=True)} if self.decision is not None else {})


class SearchJobCreate(SearchSpaceIn):
    kind: Literal[JobKind.search]
    tags: list[Tag] = Field(default_factory=list, max_length=16)


class SearchPreviewIn(SearchSpaceIn):
    """The same body as a search job (kind optional): what it would plan."""

    kind: Literal[JobKind.search] | None = None
    tags: list[Tag] = Field(default_factory=list, max_length=16, description="ignored")


class RungPublic(BaseModel):
    rung: int
    seeds: int
    episodes: int
    candidates: int = Field(description="at most this many trained at this rung")


class SearchPreviewPublic(BaseModel):
    admissible: int | None = Field(description="admissible compositions (null: more than admissible_more_than)")
    admissible_more_than: int | None
    mode: Literal["enumerated", "sampled"]
    ranked: int = Field(description="compositions stage one computes the potential of")
    free: int = Field(description="compositions of the ranges before the budget")
    types: int = Field(description="agent types of the ranges")
    varied: list[str]
    potential: Literal["exact", "heuristic"] = Field(description="the method for teams of this size and scenario")
    candidates: int = Field(description="compositions stage two trains (top + random)")
    rungs: list[RungPublic]
    episodes_most: int = Field(description="episodes stage two trains at most, summed over runs")
    space: dict[str, Any] = Field(description="the space with every default filled in")


class SearchPublic(BaseModel):
    job_id: int
    status: str
    progress: float
    phase: str | None
    request: dict[str, Any]
    results: dict[str, Any] | None = Field(description="once the job succeeded: ranked, scatter, pareto, rungs")
