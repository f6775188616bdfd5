"""The replay of one evaluation trial (GET /api/runs/{run_id}/episode)."""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, Field

from core.evaluation.replay import REPLAY_POLICIES


class Message(BaseModel):
    sender: int = Field(alias="from", description="the teammate who sent it")
    outcome: Literal["intact", "corrupted", "lost"]
    house: int | None = Field(description="where the sender was (None if lost)")
    observation: list[int] | None = Field(description="what the report said per demand (None if lost)")

    model_config = {"populate_by_name": True, "serialize_by_alias": True}


class Rewards(BaseModel):
    system: float
    belief: list[float] = Field(description="each agent's belief reward (Eq. 6)")


class EpisodeStep(BaseModel):
    t: int = Field(description="steps taken; 0 is the initial state")
    levels: list[list[int]] = Field(description="true level [house][demand]")
    positions: list[int] | None = Field(description="house of each agent this step (None at t = 0)")
    beliefs: list[list[list[list[float]]]] = Field(description="[agent][house][demand][level], each a distribution")
    observations: list[list[int]] | None = Field(description="[agent][demand]: what each agent observed")
    messages: list[list[Message]] | None = Field(description="[receiver]: what it heard from each teammate")
    rewards: Rewards | None
    score: float = Field(description="discounted system score so far")
    complete: bool = Field(description="every demand has been 0 (from the sudden event on, if any)")


class EpisodePublic(BaseModel):
    trial: int
    policy: Literal[REPLAY_POLICIES]
    knows: str | None = Field(None, description="what the policy decides from: optimum \"knows the state\"; "
                              "planner \"knows the model, decides from its own belief\"; null for the others")
    houses: int
    auxiliary: int
    demands: int
    levels: int
    agents: int
    horizon: int
    score: float
    completion_step: int | None
    failed: bool
    steps: list[EpisodeStep]
