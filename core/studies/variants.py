"""The modelling variants a study can run under: core.spec.variants (the model's open choices, MODEL's) and
the study-level ones defined here (`fig5-h30`: Fig. 5 on the paper's 30-step horizon, before the
calibration of docs/model.md "Scenarios a team can complete").

`scenario_for(variant, study, scenario)` is the study's scenario under the variant; "default" changes
nothing. Defaults are never chosen by which claims agree under which variant: the table only shows
how much each verdict depends on the choice.
"""

from __future__ import annotations

from dataclasses import replace

from core.spec import variants as model_variants
from core.spec.presets import DISASTER_RELIEF_AUX
from core.spec.specs import ScenarioSpec, SpecError, TeamSpec

# Fields of the uniform prior: with u = 0 for every agent the prior step is the identity under every form
# ((b + 0) / (1 + 0) and e^0 b + 0) and scope, so a variant changing only these changes nothing.
U_FIELDS = {"u_form", "u_scope"}

DEFAULT = "default"
FIG5_H30 = "fig5-h30"
FIG5_STUDIES = ("fig5a", "fig5b")
STUDY_LEVEL = {FIG5_H30: ("Fig. 5 on the paper's 30-step horizon (6 regular + 2 auxiliary houses, 4 agents): the "
                          "scenario before its calibration, which no policy completes", FIG5_STUDIES)}


def available() -> dict[str, dict]:
    """name -> {"description", "studies" (None: every study)}, "default" first."""
    out = {DEFAULT: {"description": "the defaults of docs/model.md", "studies": None}}
    for name, v in model_variants.VARIANTS.items():
        if name != DEFAULT:
            out[name] = {"description": v.description, "studies": list(v.studies) if v.studies else None}
    for name, (desc, studies) in STUDY_LEVEL.items():
        out[name] = {"description": desc, "studies": list(studies)}
    return out


def parse(names: str | list[str]) -> list[str]:
    """"a,b" (or a list) -> the names, "default" first whether given or not, each checked."""
    given = [n.strip() for n in (names.split(",") if isinstance(names, str) else names) if n.strip()]
    known = available()
    bad = [n for n in given if n not in known]
    if bad:
        raise SpecError("variants", f"must be among {', '.join(known)}, got {bad[0]!r}")
    return [DEFAULT] + [n for i, n in enumerate(given) if n != DEFAULT and n not in given[:i]]


def scenario_for(variant: str, study: str, scenario: ScenarioSpec, teams: list[TeamSpec] = ()) -> ScenarioSpec:
    """The study's scenario under the variant. With the study's `teams`, a variant that only changes the
    uniform prior's form or scope returns the scenario itself when no agent has u > 0 (an exact identity),
    so those runs are not trained again."""
    if variant == DEFAULT:
        return scenario
    if variant == FIG5_H30:
        return DISASTER_RELIEF_AUX if study in FIG5_STUDIES else scenario
    if variant not in available():
        raise SpecError("variant", f"must be among {', '.join(available())}, got {variant!r}")
    out = model_variants.apply(variant, scenario, study)
    no_u = bool(teams) and all(a.u == 0 for t in teams for a in t.agents)
    if no_u and replace(out, **{f: getattr(scenario, f) for f in U_FIELDS}) == scenario:
        return scenario
    return out
