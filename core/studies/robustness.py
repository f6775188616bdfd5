"""A study under several modelling variants, and the robustness table: every claim's verdict under each.

`plan(name, quick, variants=[...])` lays out the study once per variant (core.studies.variants) in one
core.experiments.pipeline plan: the default's runs keep their labels, a variant's are "<variant>:<label>", and a
variant whose runs equal an earlier one's (it changes nothing this study uses) is not trained again. Its
summary is the default's, plus `robustness`: per claim its verdict (and the point estimates' answer)
under every variant, and per variant the study's scenario and reference completion rates, so a verdict
on a scenario no policy completes is visible as such. The same plan runs as a job, in `htlab reproduce`
and on Ray; nothing here picks a default.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

from core.experiments import pipeline
from core.studies import catalog as studies
from core.studies import variants as study_variants
from core.studies.variants import DEFAULT

SEP = ":"  # "<variant>:<label>"
LEARNER = "learner="  # a robustness row of a run under another learner: "learner=<name>" (reproduce --learner)


def describe(row: str) -> str:
    """What a robustness row is: a modelling variant, or every study trained by another learner."""
    if row.startswith(LEARNER):
        return f"the default model, every study trained by the {row[len(LEARNER):]} learner (docs/model.md)"
    return study_variants.available()[row]["description"]


@dataclass(frozen=True, kw_only=True)
class RobustPlan(pipeline.Plan):
    quick: bool
    plans: dict  # variant -> its studies.StudyPlan (unprefixed labels)
    runs_of: dict  # variant -> the variant whose runs it uses (itself, or an earlier one with equal runs)

    def summary(self, results: dict[str, dict]) -> dict:
        return summarize(self, results)


def runs_key(p: pipeline.Plan) -> tuple:
    """Plans with equal keys train and evaluate the same runs (the preset label is a name, not a setting)."""
    return tuple((tuple(replace(c, preset="") for c in g.configs), g.eval) for g in p.groups)


def _prefixed(g: pipeline.Group, prefix: str) -> pipeline.Group:
    return replace(g, labels=[prefix + lab for lab in g.labels], variants=[prefix + v for v in g.variants])


def plan(name: str, quick: bool = True, *, variants: list[str] | str | None = None, **kw):
    """studies.plan(name, quick, **kw); with `variants`, a RobustPlan over "default" and each of them."""
    if not variants:
        return studies.plan(name, quick, **kw)
    plans = {v: studies.plan(name, quick, variant=v, **kw) for v in study_variants.parse(variants)}
    runs_of: dict[str, str] = {}
    seen: dict[tuple, str] = {}
    groups, order = [], []
    for v, p in plans.items():
        key = runs_key(p)
        if key in seen:
            runs_of[v] = seen[key]
            continue
        seen[key] = runs_of[v] = v
        prefix = "" if v == DEFAULT else v + SEP
        groups += [_prefixed(g, prefix) for g in p.groups]
        order += [prefix + lab for lab in p.order]
    base = plans[DEFAULT]
    return RobustPlan(base.name, groups, base.baselines, tuple(order), quick=quick, plans=plans, runs_of=runs_of)


def results_of(results: dict[str, dict], variant: str) -> dict[str, dict]:
    """The runs of one variant, under their study labels."""
    if variant == DEFAULT:
        return {k: r for k, r in results.items() if SEP not in k}
    pre = variant + SEP
    return {k[len(pre):]: r for k, r in results.items() if k.startswith(pre)}


def summarize(p: RobustPlan, results: dict[str, dict]) -> dict:
    per: dict[str, dict] = {}
    for v, sp in p.plans.items():
        src = p.runs_of[v]
        per[v] = studies.summarize(sp.name, sp, results_of(results, src)) if src == v else per[src]
    return {**per[DEFAULT], "robustness": table(p.name, per, p.runs_of)}


NOT_RUN = "not run"


def table(study: str, per: dict[str, dict | None], runs_of: dict[str, str]) -> dict:
    """{"variants", "descriptions", "claims": [{"id", "study", "statement", "verdicts", "estimates"}], "studies":
    {study: {variant: {"scenario", "horizon", "same_runs_as", "reference": {"train", "eval", "meets"}}}}}.
    A variant whose summary is None was not run for this study: its verdicts are "not run"."""
    names = list(per)
    claims = []
    for c in per[DEFAULT]["claims"]:
        by = {v: None if per[v] is None else next(x for x in per[v]["claims"] if x["id"] == c["id"]) for v in names}
        claims.append({"id": c["id"], "study": study, "statement": c["statement"],
                       "verdicts": {v: NOT_RUN if x is None else x["verdict"] for v, x in by.items()},
                       "estimates": {v: None if x is None else x["agrees"] for v, x in by.items()}})
    rows = {}
    for v in names:
        if per[v] is None:
            rows[v] = {"scenario": None, "horizon": None, "same_runs_as": None, "reference": None}
            continue
        s = per[v]["studies"][study]
        ref = s["reference"]
        rows[v] = {"scenario": s["scenario"], "horizon": s["horizon"],
                   "same_runs_as": None if runs_of[v] == v else runs_of[v],
                   "reference": {"train": ref["train"]["completion_rate"], "eval": ref["eval"]["completion_rate"],
                                 "policy": ref["eval"]["policy"], "meets": ref["meets"]}}
    return {"variants": names, "descriptions": {v: describe(v) for v in names},
            "claims": claims, "studies": {study: rows}}


def from_runs(default: dict, by_variant: dict[str, dict]) -> dict | None:
    """The robustness table from separate runs (`htlab reproduce --variant NAME` or `--learner NAME` each,
    merged): `default`'s results and each row's (a variant, or "learner=<name>"). A study a variant's run
    left out counts as the default's when the variant changes nothing it uses (its scenario is the
    default's), else its claims are "not run"; a study another learner's run left out is "not run"."""
    def part(r: dict, study: str) -> dict:
        ids = {x.id for x in studies.STUDIES[study].claims}
        return {"studies": {study: r["studies"][study]}, "claims": [c for c in r["claims"] if c["id"] in ids]}

    tables = []
    for study in default["studies"]:
        per: dict[str, dict | None] = {DEFAULT: part(default, study)}
        runs_of = {DEFAULT: DEFAULT}
        spec = studies.STUDIES[study]
        for v, r in by_variant.items():
            runs_of[v] = v
            if study in r["studies"]:
                per[v] = part(r, study)
            elif not v.startswith(LEARNER) and study_variants.scenario_for(
                    v, study, spec.scenario, [x.team for x in spec.variants]) == spec.scenario:
                per[v], runs_of[v] = per[DEFAULT], DEFAULT
            else:
                per[v] = None
        tables.append(table(study, per, runs_of))
    return merge(tables)


def merge(tables: list[dict]) -> dict | None:
    """The robustness tables of several studies as one (claims in order of their ids)."""
    if not tables:
        return None
    out = {"variants": tables[0]["variants"], "descriptions": tables[0]["descriptions"], "claims": [], "studies": {}}
    for t in tables:
        out["claims"] += t["claims"]
        out["studies"].update(t["studies"])
    out["claims"].sort(key=lambda c: int(c["id"][1:]))
    return out
