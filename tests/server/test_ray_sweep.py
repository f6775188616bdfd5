"""A sweep job on the `ray` executor (its runs farmed out as Ray tasks by the driver's farm_units) gives the
summary the local executor gives for the same body."""

from __future__ import annotations

import pytest
from server_helpers import FAST, RayApp, differences, drain

pytestmark = [pytest.mark.ray, pytest.mark.timeout(240)]

BODY = {"kind": "sweep", "preset": "fig4-nh1", "config": FAST, "episodes": 16, "trials": 20, "seeds": 2,
        "vary": [{"field": "theta", "agents": [0], "values": [0.5, 5]}]}


def strip(results: dict) -> dict:
    """The summary without run ids (each database numbers its own) and the potential's value, compared apart."""
    out = {k: v for k, v in results.items() if k != "runs"}
    out["points"] = [{k: v for k, v in p.items() if k != "potential"} for p in results["points"]]
    return out


def test_a_sweep_on_ray_matches_local(ray_instance, tmp_path, client, settings):
    with RayApp(tmp_path, runs_per_task=2) as app:  # the 4 runs as 2 tasks of 2 stacked runs
        job = app.submit(BODY)
        done = app.wait(job["id"], timeout=200)
        assert done["status"] == "succeeded", done["error"]
        assert done["result"]["ray"]["task_runs"] == [2, 2]
        got = app.client.get(f"/api/sweeps/{job['id']}").json()["results"]
    ref_job = client.post("/api/jobs", json=BODY).json()
    assert drain(settings) == ["succeeded"]
    ref = client.get(f"/api/sweeps/{ref_job['id']}").json()["results"]
    assert strip(got) == strip(ref), differences(strip(got), strip(ref))[:5]
    for a, b in zip(got["points"], ref["points"], strict=True):  # its sums follow the BLAS thread count
        assert a["potential"]["value"] == pytest.approx(b["potential"]["value"], abs=1e-12)
