"""`htlab bench`: a tiny run through the real CLI prints exactly one JSON object of the documented
shape. Only the shape is checked, never the speed (timings belong in the benchmark)."""

from __future__ import annotations

import json
import math
import os

import pytest
import torch
from plotly.offline import get_plotlyjs

from bench.cli import table
from core.learning.config import LEARNERS
from server.cli import main

SHAPE = {
    "rollout": {"batched", "reference", "pettingzoo", "ratio_reference", "ratio_pettingzoo"},
    "training": {"batched", "baseline", "ratio", "time_to_score_ratio"},
    "sweep": {"stacked_s", "separate_s", "ratio"},
}


def positive(x) -> bool:
    return isinstance(x, int | float) and math.isfinite(x) and x > 0


def test_tiny_bench_prints_one_json_object_of_the_documented_shape(capsys, tmp_path):
    page = tmp_path / "bench.html"
    assert main(["bench", "--size", "tiny", "--json", "--html", str(page)]) == 0
    out = capsys.readouterr().out
    result = json.loads(out)  # exactly one JSON document: json.loads rejects anything after it
    assert isinstance(result, dict)
    assert set(result) == set(SHAPE) | {"evaluation_2000_s", "machine", "potential", "planner", "learners", "stacking",
                                        "scaling"}
    lc = result["learners"]  # every named learner on the same three runs, its CPU per episode beside the paper's
    assert set(lc["learners"]) == set(LEARNERS) and lc["vs_paper"]["paper"] == 1.0
    for v in lc["learners"].values():
        assert v["runs"] == 3 and v["episodes"] == 16 and v["cpu_s_per_episode"] == pytest.approx(v["cpu_s"] / 48)
    pl = result["planner"]  # cold in a fresh process (the solve with its tables, the rollout), then warm
    assert pl["trials"] == 16 and pl["same_again"] and pl["states"] == 25**3
    assert all(positive(pl[k]) for k in ("solve_tables_cpu_s", "rollout_cpu_s", "warm_cpu_s", "solve_cpu_s",
                                         "tables_cpu_s", "wall_s"))
    assert pl["cpu_s"] == pytest.approx(pl["solve_tables_cpu_s"] + pl["rollout_cpu_s"])
    for size in result["potential"].values():  # the exact optimum's time and memory by scenario size
        h, n = size["houses"], size["agents"]
        assert positive(size["seconds"]) and isinstance(size["peak_mib"], float) and math.isfinite(size["peak_mib"])
        # disaster-relief: 5 levels of 2 demands per house; each agent picks one of the houses
        assert size["states"] == 5 ** (2 * h) and size["joint_actions"] == h ** n
    for section, keys in SHAPE.items():
        assert keys <= set(result[section]), section
    for key in ("batched", "reference", "pettingzoo", "ratio_reference", "ratio_pettingzoo"):
        assert positive(result["rollout"][key]), key
    for key in ("batched", "baseline", "ratio"):
        assert positive(result["training"][key]), key
    tts = result["training"]["time_to_score_ratio"]
    assert tts is None or positive(tts)  # None: the tiny race's batched learner may not get there
    assert positive(result["evaluation_2000_s"])
    for key in ("stacked_s", "separate_s", "ratio"):
        assert positive(result["sweep"][key]), key
    sw = result["sweep"]
    assert math.isclose(sw["ratio"], sw["separate_s"] / sw["stacked_s"])
    ro = result["rollout"]
    assert math.isclose(ro["ratio_reference"], ro["batched"] / ro["reference"])
    # The stacking curve: one point per team count, each with its time, per-team cost and memory.
    points = result["stacking"]["points"]
    assert [p["teams"] for p in points] == [1, 2]  # the tiny sizes
    for p in points:
        assert positive(p["round_s"]) and p["networks"] == 4 * p["teams"]
        assert math.isclose(p["per_team_s"], p["round_s"] / p["teams"])
        assert p["peak_rss_mib"] >= 0 and positive(p["allocated_mib"])
    assert points[0]["vs_one"] == 1.0 and math.isclose(points[1]["vs_one"], points[1]["round_s"] / points[0]["round_s"])
    assert points[1]["allocated_mib"] > points[0]["allocated_mib"]  # twice the networks, twice the replay
    sc = result["scaling"]
    assert [(c["houses"], c["agents"]) for c in sc["cells"]] == [(h, n) for h in sc["houses"] for n in sc["agents"]]
    for c in sc["cells"]:
        assert positive(c["rollout"]) and positive(c["training"]), c
    # The HTML page: self-contained (plotly.js inlined, nothing loaded from elsewhere), one chart per curve.
    doc = page.read_text(encoding="utf-8")
    js = get_plotlyjs()
    assert doc.startswith("<!doctype html>") and f"<script>{js}</script>" in doc
    rest = doc.replace(js, "")  # plotly.js itself names its CDN; the page around it must load nothing
    assert rest.count("Plotly.newPlot") == 6
    assert "<script src" not in rest and "cdn.plot.ly" not in rest and "https://" not in rest
    m = result["machine"]
    assert m["cpu_count"] == os.cpu_count() and m["torch_threads"] == torch.get_num_threads() and "blas_threads" in m
    # The human-readable table is made from the same object and names threads and machine.
    text = table(result)
    assert f"threads: torch {m['torch_threads']}" in text and f"{m['cpu_count']} CPUs" in text
    for word in ("rollout", "training", "evaluation", "sweep", "ratio", "stacking", "scaling", "potential", "planner",
                 "learners"):
        assert word in text
