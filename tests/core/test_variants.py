"""Modelling variants: every one is valid on every study's scenario, cites a passage, and changes only
the fields it names; "default" changes nothing."""

from __future__ import annotations

import pytest

from core.spec import variants as V
from core.spec.presets import DISASTER_RELIEF, DISASTER_RELIEF_AUX, FIREFIGHTING_CLASSIC
from core.spec.specs import ScenarioSpec, SpecError, to_dict


def _diff(a: dict, b: dict, prefix: str = "") -> set[str]:
    out = set()
    for k in a:
        if isinstance(a[k], dict):
            out |= _diff(a[k], b[k], f"{prefix}{k}.")
        elif a[k] != b[k]:
            out.add(prefix + k)
    return out


def _leaves(over: dict, prefix: str = "") -> dict[str, object]:
    out = {}
    for k, v in over.items():
        out.update(_leaves(v, f"{prefix}{k}.") if isinstance(v, dict) else {prefix + k: v})
    return out


SCENARIOS = [DISASTER_RELIEF, DISASTER_RELIEF_AUX, FIREFIGHTING_CLASSIC]


@pytest.mark.parametrize("name", list(V.VARIANTS))
@pytest.mark.parametrize("scenario", SCENARIOS, ids=lambda s: s.name)
def test_variant_changes_exactly_its_fields(name, scenario):
    """The fields that differ are the overridden fields whose value the scenario did not have already."""
    v = V.VARIANTS[name]
    out = V.apply(name, scenario)
    assert out == out.validate()
    before, after, over = _leaves(to_dict(scenario)), _leaves(to_dict(out)), _leaves(v.overrides)
    assert all(after[p] == x for p, x in over.items())  # it holds every value the variant sets
    assert _diff(to_dict(out), to_dict(scenario)) == {p for p, x in over.items() if before[p] != x}
    assert name == "default" or v.passage  # every modelling choice cites the paper
    assert v.name == name and v.description


@pytest.mark.parametrize("name", [n for n in V.VARIANTS if n != "default"])
def test_every_variant_changes_some_scenario_unless_it_pins_a_default(name):
    """A variant changes some scenario, or sets only the spec's defaults (u_additive: the paper's form, named so
    a study can ask for it whatever the default)."""
    v = V.VARIANTS[name]
    defaults = _leaves(to_dict(ScenarioSpec()))
    pins_defaults = all(defaults[p] == x for p, x in _leaves(v.overrides).items())
    assert pins_defaults or any(V.apply(name, s, st) != s for s in SCENARIOS for st in v.studies or (None,))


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
