"""Build a TrainConfig from a preset name and/or a config dict plus overrides:
the one path the CLI, the API and the studies all use."""

from __future__ import annotations

import dataclasses
from typing import Any

from core.learning.config import LearnerParams, TrainConfig, config_from_dict
from core.spec.presets import get_preset
from core.spec.specs import SpecError, to_dict


def build_config(
    preset: str | None = None,
    config: dict[str, Any] | None = None,
    *,
    episodes: int | None = None,
    seed: int | None = None,
    horizon: int | None = None,
    reward: str | None = None,
    num_envs: int | None = None,
    learner: str | None = None,
) -> TrainConfig:
    """`learner` names a learner (core.learning.config.LEARNERS): its algorithm and its settings for every
    learner field the config does not set."""
    if preset is None and config is None:
        raise SpecError("preset", "give a preset name or a config")
    if preset is not None:
        try:
            p = get_preset(preset)
        except KeyError as e:
            raise SpecError("preset", str(e.args[0]).removeprefix("preset: ")) from None
        base = {"scenario": to_dict(p.scenario), "team": to_dict(p.team), "reward": p.reward, "preset": p.name}
        if p.name == "firefighting-classic":
            base["episodes"] = 300
        if config:
            for key, value in config.items():
                if key in ("scenario", "team", "learner") and isinstance(value, dict) and key in base:
                    base[key] = {**base[key], **value}
                else:
                    base[key] = value
        data = base
    else:
        data = dict(config)
    if learner is not None:
        given = data.get("learner") or {}
        if not isinstance(given, dict):
            raise SpecError("learner", "must be an object of learner fields")
        data["learner"] = {**given, "algorithm": learner}
    cfg = config_from_dict(data)
    changes: dict[str, Any] = {}
    if episodes is not None:
        changes["episodes"] = episodes
    if seed is not None:
        changes["seed"] = seed
    if reward is not None:
        changes["reward"] = reward
    if horizon is not None:
        changes["scenario"] = dataclasses.replace(cfg.scenario, horizon=horizon)
    if num_envs is not None:
        changes["learner"] = dataclasses.replace(cfg.learner, num_envs=num_envs)
    return dataclasses.replace(cfg, **changes).validate() if changes else cfg


__all__ = ["build_config", "LearnerParams", "TrainConfig"]
