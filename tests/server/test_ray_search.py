"""A design search on the `ray` executor: stage one's potentials solved as Ray tasks (never in the driver) and
stage two's rungs farmed out as Ray tasks (farm_units once per rung) give the summary the local executor gives
(the potentials to 1e-12: their sums follow the BLAS thread count)."""

from __future__ import annotations

import pytest
from server_helpers import RayApp, differences, drain, near
from test_api_search import SMALL

pytestmark = [pytest.mark.ray, pytest.mark.timeout(240)]


def _comparable(res: dict) -> dict:
    res = {k: v for k, v in res.items() if k != "stage_one"}  # its timings
    for r in res["ranked"]:
        r["potential"] = near(r["potential"])
        r.pop("run_ids")
    for p in res["scatter"]["points"]:
        p["potential"] = near(p["potential"])
    return res


def test_search_on_ray_matches_local(ray_instance, tmp_path, client, settings, monkeypatch):
    from core.experiments import search

    def not_here(*_):
        raise AssertionError("stage one solved a potential in the driver")

    with RayApp(tmp_path, runs_per_task=2) as app:
        monkeypatch.setattr(search.Potentials, "_compute", not_here)  # the driver's process: stage one is tasks'
        job = app.submit(SMALL)
        done = app.wait(job["id"], timeout=180)
        monkeypatch.undo()
        assert done["status"] == "succeeded", done["error"]
        assert done["result"]["ray"]["task_runs"] == [2, 1, 2]  # rung 1: 3 runs as 2 tasks; rung 2: 2 runs
        assert done["progress"] == 1.0
        got = app.client.get(f"/api/searches/{job['id']}").json()["results"]
        assert sorted(i for t in got["ranked"] for ids in t["run_ids"] for i in ids) == sorted(done["run_ids"])
    client.post("/api/jobs", json=SMALL)
    assert drain(settings) == ["succeeded"]
    ref = client.get(f"/api/searches/{client.get('/api/jobs').json()['items'][0]['id']}").json()["results"]
    a, b = _comparable(got), _comparable(ref)
    assert a == b, differences(a, b)[:5]
