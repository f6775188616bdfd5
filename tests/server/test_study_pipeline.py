"""Study jobs go through core.experiments.pipeline like `htlab reproduce`: a named study's job summary is reproduce's
summary (same statistics, histograms, curves, claims), and the studies API shows the baselines and the
potential beside every variant, for named and custom studies."""

from __future__ import annotations

import json

import pytest
from server_helpers import FAST, drain

from core.studies import catalog as studies


def _same(a, b) -> None:
    assert json.loads(json.dumps(a)) == json.loads(json.dumps(b))


def _beside_every_variant(variants: list[dict]) -> None:
    for v in variants:
        assert set(v["baselines"]) == {"random", "stay", "worst", "optimum", "planner"}, v["label"]
        assert v["potential"]["method"] in ("exact", "heuristic") and "seconds" not in v["potential"]
        assert v["planner"]["method"] in ("exact", "heuristic") and "cpu_seconds" not in v["planner"]
        lo, hi = v["baselines"]["random"]["mean"], v["baselines"]["planner"]["mean"]
        assert abs(v["planner_fraction"] - (v["mean"] - lo) / (hi - lo)) < 1e-9
        assert v["potential"]["value"] > v["baselines"]["random"]["mean"]
        lo, hi = v["baselines"]["random"]["mean"], v["baselines"]["optimum"]["mean"]
        assert abs(v["potential_fraction"] - (v["mean"] - lo) / (hi - lo)) < 1e-9


def test_a_named_study_job_summarises_as_reproduce_does(client, settings):
    kw = {"episodes": 8, "seeds": 1, "trials": 16}
    job = client.post("/api/jobs", json={"kind": "study", "study": "fig4a", "quick": True, **kw}).json()
    assert drain(settings) == ["succeeded"]
    got = client.get(f"/api/studies/{job['id']}").json()["results"]
    plan = studies.plan("fig4a", True, **kw)
    ref = studies.summarize("fig4a", plan, studies.run(plan))
    _same(got["claims"], ref["claims"])
    assert got["claims"] and all(c["verdict"] in studies.VERDICTS for c in got["claims"])
    g, r = got["studies"]["fig4a"], ref["studies"]["fig4a"]
    _same({k: v for k, v in g.items() if k != "variants"}, {k: v for k, v in r.items() if k != "variants"})
    _beside_every_variant(g["variants"])
    for gv, rv in zip(g["variants"], r["variants"], strict=True):
        # reproduce shows stay and random (the job's evaluations hold every baseline): the same numbers
        def shown(v):
            return {k: {f: x for f, x in v["baselines"][k].items() if f != "potential_fraction"}
                    for k in studies.BASELINES_SHOWN}

        _same(shown(gv), shown(rv))
        strip = ("baselines", "potential", "potential_fraction")
        _same({k: v for k, v in gv.items() if k not in strip}, {k: v for k, v in rv.items() if k not in strip})


def test_a_custom_study_shows_the_baselines_and_potential_beside_every_variant(client, settings):
    body = {"kind": "study", "name": "pair", "evaluation": {"trials": 16}, "configs": [
        {"preset": p, "episodes": 8, "num_envs": 8, "config": FAST, "seed": s, "label": p}
        for p in ("fig4-nh0", "fig4-nh2") for s in (0, 1)]}
    job = client.post("/api/jobs", json=body).json()
    assert drain(settings) == ["succeeded"]
    variants = client.get(f"/api/studies/{job['id']}").json()["results"]["studies"]["pair"]["variants"]
    assert [v["label"] for v in variants] == ["fig4-nh0", "fig4-nh2"] and all(v["seeds"] == 2 for v in variants)
    _beside_every_variant(variants)
    ev = client.get(f"/api/runs/{job['run_ids'][0]}/evaluation").json()  # the lowest seed's evaluation
    assert variants[0]["baselines"]["stay"]["mean"] == ev["summary"]["baselines"]["stay"]["mean"]
    assert variants[0]["potential"]["value"] == ev["summary"]["potential"]["value"]


def test_the_report_shows_the_three_valued_verdict_and_the_same_team_note():
    from server.report import html_report, markdown

    claims = [{"id": f"C{i}", "statement": "s", "agrees": a, "verdict": v, "note": "n"}
              for i, (a, v) in enumerate([(True, "agrees"), (True, "inconclusive"), (False, "contradicts")], 1)]
    claims.append({"id": "C9", "statement": "old", "agrees": False, "note": "n"})  # a results.json from before
    res = {"meta": {"quick": True, "code_version": "x", "elapsed_s": 1.0, "machine": "m"}, "claims": claims,
           "studies": {}}
    md = markdown(res)
    assert "| C1 | s | **agrees** | yes |" in md and "| C2 | s | **inconclusive** | yes |" in md
    assert "| C3 | s | **contradicts** | no |" in md and "| C9 | old | **contradicts** | no |" in md
    page = html_report(res)
    assert "<td class='mid'>inconclusive</td>" in page and "<td class='ok'>agrees</td>" in page


def test_a_study_job_under_variants_carries_reproduce_s_robustness_table(client, settings):
    from core.studies import robustness

    kw = {"episodes": 8, "seeds": 1, "trials": 16, "variants": ["last_known"]}
    job = client.post("/api/jobs", json={"kind": "study", "study": "fig4a", "quick": True, **kw}).json()
    assert len(job["run_ids"]) == 6  # the default's 3 runs and the variant's 3
    assert drain(settings) == ["succeeded"]
    got = client.get(f"/api/studies/{job['id']}").json()["results"]
    plan = robustness.plan("fig4a", True, **kw)
    ref = plan.summary(studies.run(plan))
    _same(got["robustness"], ref["robustness"])
    _same(got["claims"], ref["claims"])
    assert got["robustness"]["variants"] == ["default", "last_known"]
    bad = client.post("/api/jobs", json={"kind": "study", "study": "fig4a", "variants": ["nonesuch"]})
    assert bad.status_code == 422
    presets = client.get("/api/presets").json()["studies"]
    fig6 = next(s for s in presets if s["name"] == "fig6")["modelling_variants"]
    assert {"default", "heavy_training"} <= {v["name"] for v in fig6}
    assert "heavy_training" not in {v["name"] for v in next(s for s in presets if s["name"] == "fig4a")
                                    ["modelling_variants"]}


def test_the_report_shows_the_robustness_table_and_the_reference():
    from server.report import html_report, markdown

    ref = {"train": {"policy": "optimum", "completion_rate": 0.97, "score": 9.0},
           "eval": {"policy": "heuristic", "completion_rate": 0.85, "score": 6.0}, "variant": "noisy0",
           "criterion": 0.8, "meets": True}
    rob = {"variants": ["default", "v"], "descriptions": {"default": "d", "v": "the v"},
           "claims": [{"id": "C3", "study": "fig5a", "statement": "s", "verdicts": {"default": "agrees",
                                                                                    "v": "inconclusive"},
                       "estimates": {"default": True, "v": True}}],
           "studies": {"fig5a": {"default": {"same_runs_as": None, "reference": {"train": 0.97, "eval": 0.85,
                                                                                 "meets": True}},
                                 "v": {"same_runs_as": "default", "reference": {"train": 0.97, "eval": 0.5,
                                                                              "meets": False}}}}}
    study = {"figure": "Fig. 5a", "title": "t", "episodes": 1, "seeds": 1, "trials": 1, "protocol": {},
             "x_label": "x", "variants": [], "scenario": "sc", "reference": ref}
    res = {"meta": {"quick": True, "code_version": "x", "elapsed_s": 1.0, "machine": "m"}, "claims": [],
           "studies": {"fig5a": study}, "robustness": rob}
    md = markdown(res)
    assert "| claim | default | v |" in md and "| C3 | agrees | inconclusive (=) |" in md
    assert "| reference completion, lowest | 85% | 50% (below 80%) |" in md
    assert "completes 97.0% of trials in training and 85.0% in evaluation" in md and "met" in md
    page = html_report(res)
    assert "<td class='mid'>inconclusive (=)</td>" in page and "Robustness" in page


def test_reproduce_merges_runs_of_different_studies():

    from server.cli.reproduce import merge

    def part(study, cid, start, end):
        rob = {"variants": ["default"], "descriptions": {"default": "d"},
               "claims": [{"id": cid, "study": study, "verdicts": {"default": "agrees"}}], "studies": {study: {}}}
        meta = {"quick": False, "code_version": "v1", "elapsed_s": end - start, "started_at": start,
                "finished_at": end, "machine": "m", "studies": [study]}
        return {"claims": [{"id": cid}], "studies": {study: {"name": study}}, "robustness": rob, "meta": meta}

    out = merge([part("fig6", "C5", 10.0, 70.0), part("fig4a", "C1", 0.0, 50.0)])  # side by side: wall 70 s
    assert [c["id"] for c in out["claims"]] == ["C1", "C5"] and set(out["studies"]) == {"fig4a", "fig6"}
    assert [c["id"] for c in out["robustness"]["claims"]] == ["C1", "C5"]
    assert out["meta"]["elapsed_s"] == 70.0 and len(out["meta"]["parts"]) == 2 and out["meta"]["code_version"] == "v1"
    with pytest.raises(SystemExit, match="more than one run"):
        merge([part("fig6", "C5", 0, 1), part("fig6", "C5", 0, 1)])


def test_reproduce_merges_runs_under_single_variants_into_the_robustness_table():
    from server.cli.reproduce import merge

    def run(variant, studies_claims):
        ref = {"train": {"completion_rate": 1.0, "policy": "optimum"}, "eval": {"completion_rate": 0.9,
                                                                                 "policy": "optimum"}, "meets": True}
        return {"claims": [{"id": c, "statement": c, "verdict": v, "agrees": v == "agrees"}
                           for _, c, v in studies_claims],
                "studies": {s: {"scenario": f"sc-{variant}", "horizon": 30, "reference": ref}
                            for s, _, _ in studies_claims},
                "meta": {"quick": True, "code_version": "v", "elapsed_s": 1.0, "machine": "m", "variant": variant,
                         "studies": [s for s, _, _ in studies_claims]}}

    out = merge([run("default", [("fig4a", "C1", "agrees"), ("fig6", "C5", "inconclusive")]),
                 run("heavy_training", [("fig6", "C5", "contradicts")]),
                 run("last_known", [("fig6", "C5", "agrees")])])
    assert set(out["studies"]) == {"fig4a", "fig6"} and [c["id"] for c in out["claims"]] == ["C1", "C5"]
    rob = out["robustness"]
    assert rob["variants"] == ["default", "heavy_training", "last_known"]
    c1, c5 = rob["claims"]
    # heavy_training changes nothing Fig. 4a uses: the default's verdict; last_known does, and was not run there
    assert c1["verdicts"] == {"default": "agrees", "heavy_training": "agrees", "last_known": "not run"}
    assert rob["studies"]["fig4a"]["heavy_training"]["same_runs_as"] == "default"
    assert c5["verdicts"] == {"default": "inconclusive", "heavy_training": "contradicts", "last_known": "agrees"}


def test_reproduce_merges_runs_under_another_learner_as_rows():
    from server.cli.reproduce import merge
    from server.report import robustness_rows

    def run(learner, verdicts, variant="default"):
        ref = {"train": {"completion_rate": 1.0, "policy": "optimum"}, "eval": {"completion_rate": 0.9,
                                                                                 "policy": "optimum"}, "meets": True}
        meta = {"quick": False, "code_version": "v", "elapsed_s": 1.0, "machine": "m", "variant": variant,
                "studies": ["fig4a", "fig6"]}
        if learner is not None:  # runs written before --learner have none: the paper's
            meta["learner"] = learner
        return {"claims": [{"id": c, "statement": c, "verdict": v, "agrees": v == "agrees", "note": "n"}
                           for c, v in verdicts.items()],
                "studies": {"fig4a": {"scenario": "s", "horizon": 30, "reference": ref},
                            "fig6": {"scenario": "s", "horizon": 30, "reference": ref}}, "meta": meta}

    out = merge([run(None, {"C1": "agrees", "C5": "inconclusive"}),
                 run("guided", {"C1": "contradicts", "C5": "agrees"})])
    rob = out["robustness"]
    assert rob["variants"] == ["default", "learner=guided"]
    assert [c["verdicts"] for c in rob["claims"]] == [{"default": "agrees", "learner=guided": "contradicts"},
                                                       {"default": "inconclusive", "learner=guided": "agrees"}]
    assert "guided learner" in rob["descriptions"]["learner=guided"]
    assert [c["verdict"] for c in out["claims"]] == ["agrees", "inconclusive"]  # the paper learner's are the claims
    head, rows = robustness_rows(rob)  # report.md's robustness table: a column per learner
    assert "learner=guided" in head and rows[:2] == [["C1", "agrees", "contradicts"], ["C5", "inconclusive", "agrees"]]
    with pytest.raises(SystemExit, match="both a variant and another learner"):
        merge([run(None, {"C1": "agrees"}), run("guided", {"C1": "agrees"}, variant="last_known")])
