"""GET /api/compare?runs=1,2,3 and /api/compare.csv: learning curves on one episode axis, and summaries."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Query, Response

from ...csvout import csv_response
from ..deps import StorageDep
from ..errors import ApiError
from ..present import align, curve_points, run_public
from ..schemas.common import MAX_ID, ErrorPublic, IntIn
from ..schemas.runs import ComparePublic

router = APIRouter(tags=["compare"])
MAX_COMPARE = 20
RunsParam = Annotated[str, Query(max_length=400, description=f"comma-separated run ids, 1..{MAX_COMPARE} of them")]
Window = Annotated[IntIn(1, 1000), Query(description="episodes in the rolling mean / std")]
ERRORS = {404: {"model": ErrorPublic}, 422: {"model": ErrorPublic}}


def parse_ids(text: str) -> list[int]:
    parts = [p.strip() for p in text.split(",") if p.strip()]
    if not 1 <= len(parts) <= MAX_COMPARE:
        raise ApiError(422, f"runs: must list 1..{MAX_COMPARE} run ids, got {len(parts)}", "runs")
    ids = []
    for p in parts:
        if not p.isdigit() or not 1 <= int(p) <= MAX_ID:
            raise ApiError(422, f"runs: must be comma-separated positive integers, got {p[:20]!r}", "runs")
        if int(p) not in ids:
            ids.append(int(p))
    return ids


def _load(storage, ids: list[int], window: int):
    runs = storage.get_runs(ids)
    missing = sorted(set(ids) - {r["id"] for r in runs})
    if missing:
        raise ApiError(404, f"runs: run {missing[0]} not found", "runs")
    curves = {r["id"]: curve_points(storage.curve(r["id"]), window, None) for r in runs}
    episodes, cols = align(curves)
    return runs, episodes, cols


@router.get("/compare", response_model=ComparePublic, responses=ERRORS)
def compare(storage: StorageDep, runs: RunsParam, window: Window = 20):
    ids = parse_ids(runs)
    rows, episodes, cols = _load(storage, ids, window)
    evals = {}
    for r in rows:
        ev = storage.evaluation(r["id"], with_trials=False)
        evals[str(r["id"])] = None if ev is None else {"eval_id": ev["id"], "protocol": ev["protocol"],
                                                       **ev["summary"]}
    return {"window": window, "episode": episodes,
            "series": [{"run_id": r["id"], "label": r["label"], **cols[r["id"]]} for r in rows],
            "runs": [run_public(r) for r in rows], "evaluations": evals}


@router.get("/compare.csv", responses=ERRORS, response_class=Response)
def compare_csv(storage: StorageDep, runs: RunsParam, window: Window = 20):
    """One row per episode; per run r: run<r>_system_score, run<r>_system_score_mean<w>, run<r>_system_score_std<w>,
    run<r>_belief_reward, run<r>_belief_reward_mean<w>, run<r>_belief_reward_std<w> (empty where a run has no
    such episode)."""
    ids = parse_ids(runs)
    rows, episodes, cols = _load(storage, ids, window)
    names = {"system_score": "system_score", "system_score_mean": f"system_score_mean{window}",
             "system_score_std": f"system_score_std{window}", "belief_reward": "belief_reward",
             "belief_reward_mean": f"belief_reward_mean{window}", "belief_reward_std": f"belief_reward_std{window}"}
    header = ["episode", *(f"run{r['id']}_{n}" for r in rows for n in names.values())]
    out = []
    for i, e in enumerate(episodes):
        row = {"episode": e}
        for r in rows:
            for k, n in names.items():
                row[f"run{r['id']}_{n}"] = cols[r["id"]][k][i]
        out.append(row)
    return csv_response(out, f"htlab-compare-runs-{'-'.join(map(str, ids))}.csv", header)
