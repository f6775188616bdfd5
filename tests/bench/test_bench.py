"""`htlab bench`: a tiny run through the real CLI prints exactly one JSON object of the documented
shape. Only the shape is checked, never the speed (timings belong in the benchmark)."""

from __future__ import annotations

import json
import math

from bench.cli import table
from server.cli import main

SHAPE = {
    "rollout": {"batched", "reference", "pettingzoo", "ratio_reference", "ratio_pettingzoo"},
    "training": {"batched", "baseline", "ratio", "time_to_score_ratio"},
    "sweep": {"stacked_s", "separate_s", "ratio"},
}


def positive(x) -> bool:
    return isinstance(x, int | float) and math.isfinite(x) and x > 0


def test_tiny_bench_prints_one_json_object_of_the_documented_shape(capsys):
    assert main(["bench", "--size", "tiny", "--json"]) == 0
    out = capsys.readouterr().out
    result = json.loads(out)  # exactly one JSON document: json.loads rejects anything after it
    assert isinstance(result, dict)
    assert set(result) == set(SHAPE) | {"evaluation_2000_s", "machine", "potential"}
    for size in result["potential"].values():  # the exact optimum's time and memory by scenario size
        assert positive(size["seconds"]) and size["peak_mib"] >= 0 and size["states"] >= 1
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
    m = result["machine"]
    assert m["cpu_count"] and m["torch_threads"] >= 1 and "blas_threads" in m
    # The human-readable table is made from the same object and names threads and machine.
    text = table(result)
    assert "threads: torch" in text and "CPUs" in text
    for word in ("rollout", "training", "evaluation", "sweep", "ratio"):
        assert word in text
