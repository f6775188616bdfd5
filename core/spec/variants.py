"""Modelling variants: the open modelling choices of docs/model.md as named scenario overrides.

Each variant changes scenario-spec fields only (the options of core/spec/specs.py), cites the paper
passage that allows it, and may be limited to some studies (`studies`; None: every study).
`apply(name, scenario)` returns the scenario under the variant, validated; "default" changes
nothing. `htlab reproduce --variants NAME,...` runs the studies under each (core/studies/catalog.py).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from core.spec.specs import ScenarioSpec, SpecError, scenario_from_dict, to_dict

OBS_FLOOR = 0.01  # below the smallest non-zero entry of the default observation table (0.025 at sensing 5)


@dataclass(frozen=True)
class Variant:
    name: str
    description: str
    passage: str  # the paper's words that leave the choice open
    overrides: dict[str, Any] = field(default_factory=dict)  # scenario fields; sub-specs as nested dicts
    studies: tuple[str, ...] | None = None  # the studies it applies to (None: all); others run unchanged

    def applies_to(self, study: str | None) -> bool:
        return self.studies is None or study is None or study in self.studies


_U = ("Sec. III-B3: \"we define a parameter u called uniform prior that adjusts belief probability distributions "
      "before receiving observation ... to what extent an agent takes the risk of trusting recent observations "
      "rather than the past experience\"")

VARIANTS: dict[str, Variant] = {v.name: v for v in (
    Variant("default", "the scenario as it is: no override", "", {}),
    Variant("u_additive", "uniform prior in the original form (bbar + u) / (1 + L u)", _U, {"u_form": "additive"}),
    Variant("u_mixture", "uniform prior as a mixture toward uniform, e^-u bbar + (1 - e^-u) / L: u a forgetting "
            "rate per step (memory about 1/u steps)", _U, {"u_form": "mixture"}),
    Variant("u_news", "the uniform prior only on houses the agent has news of this step", _U
            + "; Fig. 2(a): the SE and IE update the beliefs of the tasks observed and communicated",
            {"u_scope": "news"}),
    Variant("last_known", "agents not heard this step are predicted at the house of their last header heard",
            "Sec. IV (Conclusion): \"additional types of information can be included into the belief, as the "
            "operational scenario may require. Examples include information regarding previous assignments\"",
            {"unheard": "last_known"}),
    Variant("per_level", "Eq. 6's partial credit per severity level removed (1 - l / (L - 1) per task, l its "
            "b_th-quantile level) instead of per task done",
            "Sec. II-B (Eq. 6): \"The level completion reward R_l is the mission goal reward describing how much "
            "reward is received at each task severity level l\"", {"credit": "per_level"}),
    Variant("heavy_training", "Fig. 6 trains from the heavy initial distribution it is evaluated on",
            "Sec. III-B2: \"The performance evaluation includes 1000 realizations with random but heavy (>= 3) "
            "initial demand levels\" (the training start is not given)", {"initial": "heavy"}, ("fig6",)),
    Variant("obs_floor", f"every observation outcome keeps probability at least {OBS_FLOOR} "
            "(max(O, floor), renormalised)",
            "Sec. II-A: \"O := Pr(z|s, a) is the observation probability\" (no form given); \"Agents with higher "
            "sensing capabilities receive accurate information with higher probabilities\"",
            {"observation": {"floor": OBS_FLOOR}}),
)}


def _merge(base: dict, over: dict) -> dict:
    out = dict(base)
    for k, v in over.items():
        out[k] = _merge(base[k], v) if isinstance(v, dict) and isinstance(base.get(k), dict) else v
    return out


def get(name: str) -> Variant:
    if name not in VARIANTS:
        raise SpecError("variant", f"must be one of {', '.join(VARIANTS)}, got {name!r}")
    return VARIANTS[name]


def apply(variant_name: str, scenario: ScenarioSpec, study: str | None = None) -> ScenarioSpec:
    """The scenario under the variant (validated). With `study`, a variant limited to other
    studies returns the scenario unchanged."""
    v = get(variant_name)
    if not v.overrides or not v.applies_to(study):
        return scenario
    return scenario_from_dict(_merge(to_dict(scenario), v.overrides))


def parse(names: str) -> list[str]:
    """"a,b" -> ["a", "b"], each checked (a one-line SpecError naming the unknown one)."""
    out = [n.strip() for n in names.split(",") if n.strip()]
    for n in out:
        get(n)
    return out
