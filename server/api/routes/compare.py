"""GET /api/compare?runs=1,2,3 and /api/compare.csv: learning curves on one episode axis, the groups of
seeds of one design with their statistics (server/api/compare_groups.py), and summaries."""

from __future__ import annotations

import re
from typing import Annotated, Literal

from fastapi import APIRouter, Query, Request, Response

from ...csvout import csv_response
from .. import caching
from ..compare_groups import METRICS, SUMMARY_COLUMNS, compare_groups, summary_rows
from ..deps import StorageDep
from ..errors import ApiError
from ..present import align, curve_points, run_public
from ..schemas.common import ID_PATTERN, MAX_ID, Bool, ErrorPublic, IntIn, list_pattern
from ..schemas.runs import ComparePublic

router = APIRouter(tags=["compare"])
MAX_COMPARE = 20
RUNS_TEXT = f"comma-separated run ids (1..{MAX_ID}), 1..{MAX_COMPARE} of them"
RUNS_PATTERN = list_pattern(ID_PATTERN, MAX_COMPARE, required=True, text=RUNS_TEXT)
RunsParam = Annotated[str, Query(max_length=400, pattern=RUNS_PATTERN, description=RUNS_TEXT)]
Window = Annotated[IntIn(1, 1000), Query(description="episodes in the rolling mean / std")]
Group = Annotated[Bool, Query(description="group runs whose configs differ only in the seed (else one per run)")]
ERRORS = {404: {"model": ErrorPublic}, 422: {"model": ErrorPublic}}
CACHED = {**ERRORS, **caching.NOT_MODIFIED}  # over finished runs only
ASCII_ID = re.compile(r"[0-9]+")  # str.isdigit() also takes superscripts and other scripts' digits


def parse_ids(text: str) -> list[int]:
    """The ids of `runs`, first occurrence order, duplicates dropped (the query pattern checked the form)."""
    parts = [p.strip() for p in text.split(",") if p.strip()]
    if not 1 <= len(parts) <= MAX_COMPARE:
        raise ApiError(422, f"runs: must list 1..{MAX_COMPARE} run ids, got {len(parts)}", "runs")
    ids = []
    for p in parts:
        if not ASCII_ID.fullmatch(p) or not 1 <= int(p) <= MAX_ID:
            raise ApiError(422, f"runs: must be {RUNS_TEXT}, got {p[:20]!r}", "runs")
        if int(p) not in ids:
            ids.append(int(p))
    return ids


def _runs(storage, ids: list[int]) -> list[dict]:
    runs = storage.get_runs(ids)
    missing = sorted(set(ids) - {r["id"] for r in runs})
    if missing:
        raise ApiError(404, f"runs: run {missing[0]} not found", "runs")
    return runs


def _load(storage, runs: list[dict], window: int):
    curves = {r["id"]: curve_points(storage.curve(r["id"]), window, None) for r in runs}
    episodes, cols = align(curves)
    return runs, episodes, cols


def _groups(storage, rows, episodes, cols, grouped: bool) -> tuple[list[dict], dict]:
    evs = storage.latest_trials([r["id"] for r in rows])
    trials = {rid: ev["trials"] for rid, ev in evs.items()}
    return compare_groups(rows, cols, len(episodes), trials, grouped), evs


@router.get("/compare", response_model=ComparePublic, responses=CACHED)
def compare(storage: StorageDep, runs: RunsParam, request: Request, response: Response, window: Window = 20,
            group: Group = True):
    """Curves aligned on one episode axis, per run and per group of seeds, with the groups' summary
    statistics (t-intervals of means, Wilson interval of the failure rate) over their evaluations' trials.
    Over finished runs only, the answer has an ETag (304 when none of them changed)."""
    ids = parse_ids(runs)
    found_runs = _runs(storage, ids)
    tag = caching.runs_tag(request, found_runs)
    caching.check(request, tag, response)
    rows, episodes, cols = _load(storage, found_runs, window)
    groups, evs = _groups(storage, rows, episodes, cols, group)
    evals = {}
    for r in rows:
        ev = evs.get(r["id"])
        evals[str(r["id"])] = None if ev is None else {"eval_id": ev["id"], "protocol": ev["protocol"],
                                                       **ev["summary"]}
    return {"window": window, "grouped": group, "episode": episodes,
            "series": [{"run_id": r["id"], "label": r["label"], **cols[r["id"]]} for r in rows],
            "groups": groups, "runs": [run_public(r) for r in rows], "evaluations": evals}


@router.get("/compare.csv", responses=CACHED, response_class=Response)
def compare_csv(storage: StorageDep, runs: RunsParam, request: Request, window: Window = 20, group: Group = True,
                table: Annotated[Literal["curves", "summary"], Query(description="which table")] = "curves"):
    """`table=curves`: one row per episode; per run r: run<r>_system_score, run<r>_system_score_mean<w>,
    run<r>_system_score_std<w>, run<r>_belief_reward, run<r>_belief_reward_mean<w>, run<r>_belief_reward_std<w>
    (empty where a run has no such episode); then per group g (1, 2, ... as in GET /api/compare):
    group<g>_<metric>_mean<w>, group<g>_<metric>_std<w>, group<g>_<metric>_n.
    `table=summary`: one row per group with its summary statistics, and per evaluated run (space-separated)
    its potential and planner fractions and the optimum's and planner's mean scores."""
    ids = parse_ids(runs)
    found_runs = _runs(storage, ids)
    tag = caching.runs_tag(request, found_runs)
    caching.check(request, tag)
    rows, episodes, cols = _load(storage, found_runs, window)
    groups, evs = _groups(storage, rows, episodes, cols, group)
    if table == "summary":
        return caching.mark(csv_response(summary_rows(groups, evs),
                                         f"htlab-compare-runs-{'-'.join(map(str, ids))}-summary.csv",
                                         SUMMARY_COLUMNS), tag)
    names = {"system_score": "system_score", "system_score_mean": f"system_score_mean{window}",
             "system_score_std": f"system_score_std{window}", "belief_reward": "belief_reward",
             "belief_reward_mean": f"belief_reward_mean{window}", "belief_reward_std": f"belief_reward_std{window}"}
    gnames = {(m, k): f"{m}_{k}{window if k != 'n' else ''}" for m in METRICS for k in ("mean", "std", "n")}
    header = ["episode", *(f"run{r['id']}_{n}" for r in rows for n in names.values()),
              *(f"group{j + 1}_{n}" for j in range(len(groups)) for n in gnames.values())]
    out = []
    for i, e in enumerate(episodes):
        row = {"episode": e}
        for r in rows:
            for k, n in names.items():
                row[f"run{r['id']}_{n}"] = cols[r["id"]][k][i]
        for j, g in enumerate(groups):
            for (m, k), n in gnames.items():
                row[f"group{j + 1}_{n}"] = g["curves"][m][k][i]
        out.append(row)
    return caching.mark(csv_response(out, f"htlab-compare-runs-{'-'.join(map(str, ids))}.csv", header), tag)
