"""Modelling variants: every one is valid on every study's scenario, cites a passage, and changes only
the fields it names; "default" changes nothing."""

from __future__ import annotations

import pytest

from core.spec import variants as V
from core.spec.presets import DISASTER_RELIEF, DISASTER_RELIEF_AUX, FIREFIGHTING_CLASSIC
from core.spec.specs import SpecError, to_dict


def _diff(a: dict, b: dict, prefix: str = "") -> set[str]:
    out = set()
    for k in a:
        if isinstance(a[k], dict):
            out |= _diff(a[k], b[k], f"{prefix}{k}.")
        elif a[k] != b[k]:
            out.add(prefix + k)
    return out


def _paths(over: dict, prefix: str = "") -> set[str]:
    return {p for k, v in over.items() for p in (_paths(v, f"{prefix}{k}.") if isinstance(v, dict) else {prefix + k})}


@pytest.mark.parametrize("name", list(V.VARIANTS))
@pytest.mark.parametrize("scenario", [DISASTER_RELIEF, DISASTER_RELIEF_AUX])
def test_variant_changes_exactly_its_fields(name, scenario):
    v = V.VARIANTS[name]
    out = V.apply(name, scenario)
    assert out == out.validate()
    assert _diff(to_dict(out), to_dict(scenario)) <= _paths(v.overrides)
    assert name == "default" or v.passage  # every modelling choice cites the paper
    assert v.name == name and v.description


def test_default_is_no_override_and_unknown_names_are_one_line_errors():
    assert V.VARIANTS["default"].overrides == {}
    assert V.apply("default", FIREFIGHTING_CLASSIC) is FIREFIGHTING_CLASSIC
    with pytest.raises(SpecError) as e:
        V.parse("default, nope")
    assert e.value.field == "variant" and "u_mixture" in str(e.value) and "\n" not in str(e.value)
    assert V.parse(" default,u_news ,") == ["default", "u_news"]


def test_a_variant_limited_to_some_studies_leaves_the_others_unchanged():
    assert V.apply("heavy_training", DISASTER_RELIEF, "fig6").initial == "heavy"
    assert V.apply("heavy_training", DISASTER_RELIEF, "fig4a") is DISASTER_RELIEF
    assert V.apply("u_news", DISASTER_RELIEF, "fig4a").u_scope == "news"
