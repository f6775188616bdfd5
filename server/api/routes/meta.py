"""GET /api/health, /api/presets, /api/model."""

from __future__ import annotations

from typing import Annotated, Literal

from fastapi import APIRouter, Query, Request

from core.learning.config import DEFAULT_LEARNER, LEARNER_COSTS, LEARNER_DESCRIPTIONS, LEARNERS, default_learner
from core.model.table_views import model_json
from core.spec.presets import PRESETS, SCENARIOS
from core.spec.specs import to_dict
from core.studies import catalog as studies
from core.studies import variants as study_variants

from ...versioning import code_version
from ..deps import StorageDep
from ..schemas import bounds
from ..schemas.common import ErrorPublic
from ..schemas.jobs import MAX_STUDY_CONFIGS
from ..schemas.meta import HealthPublic, PresetsPublic

router = APIRouter(tags=["meta"])


@router.get("/health", response_model=HealthPublic)
def health(request: Request, storage: StorageDep):
    ex = getattr(request.app.state, "executor", None)
    return {"status": "ok", "version": code_version(), "schema_version": storage.schema_version(),
            "jobs": storage.job_counts(), "executor": ex.info() if ex is not None else None}


def _studies() -> list[dict]:
    known = study_variants.available()
    out = []
    for name, s in studies.STUDIES.items():
        out.append({"name": name, "title": s.title, "figure": getattr(s, "figure", ""),
                    "x_label": getattr(s, "x_label", ""),
                    "variants": [v.label for v in getattr(s, "variants", ())],
                    # the modelling variants that change something this study uses (POST a job's `variants`)
                    "modelling_variants": [{"name": k, "description": v["description"]} for k, v in known.items()
                                           if v["studies"] is None or name in v["studies"]],
                    "scenario": getattr(getattr(s, "scenario", None), "name", None)})
    return out


@router.get("/presets", response_model=PresetsPublic)
def presets():
    teams = [{"name": p.name, "description": p.description, "scenario": p.scenario.name, "reward": p.reward,
              "agents": p.team.n, "team": to_dict(p.team)} for p in PRESETS.values()]
    scenarios = [{**to_dict(s), "name": name} for name, s in SCENARIOS.items()]
    limits = {**bounds.limits(), "study_configs": [1, MAX_STUDY_CONFIGS]}
    return {"teams": teams, "scenarios": scenarios, "studies": _studies(), "limits": limits,
            "learners": [{"name": k, "description": LEARNER_DESCRIPTIONS[k], "default": k == DEFAULT_LEARNER,
                          "learner": to_dict(v), "cost": LEARNER_COSTS[k]} for k, v in LEARNERS.items()],
            "defaults": {"learner": to_dict(default_learner()), "learner_name": DEFAULT_LEARNER}}


PresetParam = Annotated[Literal[tuple(PRESETS)], Query(description="a preset name (GET /api/presets)")]


@router.get("/model", responses={422: {"model": ErrorPublic}})
def model(preset: PresetParam):
    """The model's tables for a preset's scenario and team size (what `htlab model --json` prints)."""
    p = PRESETS[preset]
    return model_json(p.scenario, p.team.n)
