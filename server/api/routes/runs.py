"""Runs: list (a page of briefs, filtered), facets, detail, tag and label edits, delete, learning curve
(JSON, CSV), evaluation (JSON, CSV)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Annotated, Literal

from fastapi import APIRouter, Body, Depends, Path, Query, Request, Response

from storage import RunBusy

from ...csvout import csv_response
from .. import caching
from ..deps import SettingsDep, StorageDep, found
from ..errors import ApiError
from ..present import curve_points, iso, run_detail, run_facets, run_list_item
from ..schemas.common import MAX_ID, ErrorPublic, IntIn, PresetName, Tag
from ..schemas.runs import RUN_SORTS, CurvePublic, EvaluationPublic, RunDetail, RunEdit, RunFacets, RunIds, RunsPublic
from .jobs import StatusParam, parse_statuses

router = APIRouter(prefix="/runs", tags=["runs"])
Id = Annotated[IntIn(1, MAX_ID), Path(description="run id")]
Window = Annotated[IntIn(1, 1000), Query(description="episodes in the rolling mean / std")]
After = Annotated[IntIn(-1, 10**9), Query(description="only points with episode > after (live polling)")]
EvalId = Annotated[IntIn(1, MAX_ID), Query(description="a specific evaluation; default the latest")]
ERRORS = {404: {"model": ErrorPublic}, 409: {"model": ErrorPublic}, 422: {"model": ErrorPublic}}
CACHED = {**ERRORS, **caching.NOT_MODIFIED}  # a finished run's answers have an ETag
SORT_VALUES = [*RUN_SORTS, *(f"-{s}" for s in RUN_SORTS)]
# the keys storage/runs.py builds: f<fire>r<rescue>s<sensing>c<comm>[t<theta>] per agent, joined by "-"
TEAM_KEY = r"^f[0-9]+r[0-9]+s[0-9]+c[0-9]+(t[0-9.eE+-]+)?(-f[0-9]+r[0-9]+s[0-9]+c[0-9]+(t[0-9.eE+-]+)?)*$"
TeamKey = Annotated[str, Query(min_length=8, max_length=512, pattern=TEAM_KEY,
                               description="a team's key (`team.key` of a listed run, or GET /api/runs/facets)")]
ScenarioKey = Annotated[str, Query(min_length=1, max_length=96, pattern=r"^[A-Za-z0-9_.:+/ -]+$",
                                   description="a scenario's name (all its sizes) or key <name>:<houses>h:T<horizon>")]
Search = Annotated[str, Query(max_length=64, description="every word a case-insensitive substring of the label "
                                                        "or the preset, or a run's id (12 or #12)")]
LIMIT_MAX = 1000
IDS_MAX = 10_000  # GET /api/runs/ids: "select every match" on the Runs page


def get_or_404(storage, run_id: int) -> dict:
    return found(storage.get_run(run_id), "run", run_id)


@dataclass
class RunFilters:
    """The filters GET /api/runs and GET /api/runs/ids share: one list of names, bounds and descriptions."""

    status: StatusParam = None
    preset: Annotated[PresetName, Query(description="the preset the run was made from")] = None
    team: TeamKey = None
    scenario: ScenarioKey = None
    tag: Annotated[Tag, Query(description="runs carrying this tag")] = None
    job_id: Annotated[IntIn(1, MAX_ID), Query(description="runs of this job")] = None
    q: Search = None

    def storage_args(self) -> dict:
        return {"status": parse_statuses(self.status), "preset": self.preset, "team": self.team,
                "scenario": self.scenario, "tag": self.tag, "job_id": self.job_id, "q": self.q}


Filters = Annotated[RunFilters, Depends()]


@router.get("", response_model=RunsPublic, responses=ERRORS)
def list_runs(storage: StorageDep, filters: Filters,
              sort: Annotated[Literal[tuple(SORT_VALUES)],
                              Query(description=f"one of {', '.join(RUN_SORTS)}; prefix - for descending")] = "-id",
              limit: Annotated[IntIn(1, LIMIT_MAX), Query(description="runs per page")] = 100,
              offset: Annotated[IntIn(0, 10**9), Query(description="runs skipped before the page")] = 0):
    """A page of runs, each with its team and scenario in short form, its seed, reward, status and latest
    evaluation score: one query, no config. `total` counts every run that matches the filters."""
    items, total = storage.list_runs(**filters.storage_args(), sort=sort, limit=limit, offset=offset, brief=True)
    return {"items": [run_list_item(r) for r in items], "count": total, "total": total, "limit": limit,
            "offset": offset}


@router.get("/ids", response_model=RunIds, responses=ERRORS)
def list_run_ids(storage: StorageDep, filters: Filters,
                 limit: Annotated[IntIn(1, IDS_MAX), Query(description="at most this many ids")] = IDS_MAX):
    """The ids of every run that matches the same filters as GET /api/runs, newest first (at most `limit`),
    and `total`, the count of all that match: the Runs page's "select every match"."""
    ids, total = storage.run_ids(**filters.storage_args(), limit=limit)
    return {"ids": ids, "total": total, "complete": len(ids) == total}


@router.get("/facets", response_model=RunFacets, responses=ERRORS)
def get_facets(storage: StorageDep):
    """What the list's filters can be set to (teams, scenarios, presets, tags, statuses), each with its count."""
    return run_facets(storage.run_facets())


@router.get("/{run_id}", response_model=RunDetail, responses=CACHED)
def get_run(storage: StorageDep, run_id: Id, request: Request, response: Response):
    """A run with its config and evaluations. A finished run's answer has an ETag (304 when it is unchanged)."""
    run = get_or_404(storage, run_id)
    tag = caching.run_tag(request, run)
    caching.check(request, tag, response)
    return run_detail(run, storage.evaluations_for_run(run_id))


EDIT_EXAMPLES = {"set tags": {"value": {"tags": ["baseline", "paper-fig4"]}},
                 "rename": {"value": {"label": "fig4 with one noisy agent"}}}


@router.patch("/{run_id}", response_model=RunDetail, responses=ERRORS)
def edit_run(storage: StorageDep, run_id: Id, body: Annotated[RunEdit, Body(openapi_examples=EDIT_EXAMPLES)]):
    """Set a run's tags (the list replaces the old one; duplicates dropped) and/or its label."""
    tags = None if body.tags is None else list(dict.fromkeys(body.tags))
    run = found(storage.edit_run(run_id, tags=tags, label=body.label), "run", run_id)
    return run_detail(run, storage.evaluations_for_run(run_id))


@router.delete("/{run_id}", status_code=204, responses=ERRORS)
def delete_run(storage: StorageDep, settings: SettingsDep, run_id: Id):
    """Delete a run, its curve, its evaluations and its checkpoint. 409 while a job uses it."""
    get_or_404(storage, run_id)
    try:
        storage.delete_run(run_id)
    except RunBusy as e:
        raise ApiError(409, f"run_id: {e}", "run_id") from None
    settings.files.delete(run_id)
    return Response(status_code=204)


def _curve(storage, run_id: int, window: int, after: int | None, limit: int | None) -> tuple[dict, list[dict]]:
    ctx_after = None if after is None else after - window  # earlier points give the rolling stats context
    run, pts = storage.run_with_curve(run_id, ctx_after, None if limit is None else limit + window)
    if run is None:
        raise ApiError(404, f"run {run_id} not found", "run_id")
    out = curve_points(pts, window, after)
    return run, out if limit is None else out[:limit]


@router.get("/{run_id}/curve", response_model=CurvePublic, responses=CACHED)
def get_curve(storage: StorageDep, run_id: Id, request: Request, response: Response, window: Window = 20,
              after: After = None,
              limit: Annotated[IntIn(1, 1_000_000), Query(description="at most this many points")] = None):
    """The learning curve, one point per episode, with a trailing rolling mean / std.
    Poll with ?after=<last_episode> to get only the points written since; page with ?after=&limit=.
    A finished run's curve has an ETag (304 when it is unchanged)."""
    tag = caching.run_tag(request, get_or_404(storage, run_id))
    caching.check(request, tag, response)
    run, pts = _curve(storage, run_id, window, after, limit)
    last = pts[-1]["episode"] if pts else after
    return {"run_id": run_id, "status": run["status"], "episodes_done": run["episodes_done"],
            "episodes_total": run["episodes_total"], "window": window, "after": after, "last_episode": last,
            "points": pts}


@router.get("/{run_id}/curve.csv", responses=CACHED, response_class=Response)
def get_curve_csv(storage: StorageDep, run_id: Id, request: Request, window: Window = 20):
    """Columns: episode, system_score, belief_reward, belief_reward_a<i> per agent, epsilon, and the rolling
    system_score_mean<w>, system_score_std<w>, belief_reward_mean<w>, belief_reward_std<w>."""
    tag = caching.run_tag(request, get_or_404(storage, run_id))
    caching.check(request, tag)
    run, pts = storage.run_with_curve(run_id)
    if run is None:
        raise ApiError(404, f"run {run_id} not found", "run_id")
    n = len(run["config"]["team"]["agents"])
    stats = [f"{b}_{s}" for b in ("system_score", "belief_reward") for s in ("mean", "std")]
    cols = ["episode", "system_score", "belief_reward", *(f"belief_reward_a{i}" for i in range(n)), "epsilon",
            *(f"{c}{window}" for c in stats)]
    rows = []
    for p in curve_points(pts, window, None):  # the JSON curve's rolling statistics (core.stats), flat
        row = {k: p[k] for k in ("episode", "system_score", "belief_reward", "epsilon")}
        row.update({f"belief_reward_a{i}": v for i, v in enumerate(p["agent_belief_rewards"])})
        row.update({f"{c}{window}": p[c] for c in stats})
        rows.append(row)
    return caching.mark(csv_response(rows, f"htlab-run{run_id}-{run['label'] or 'run'}-curve.csv", cols), tag)


def _evaluation(storage, run_id: int, eval_id: int | None, trial: int | None = None) -> dict:
    ev = storage.evaluation(run_id, eval_id, trial=trial)
    if ev is None:
        what = f"evaluation {eval_id} of run {run_id}" if eval_id else f"an evaluation of run {run_id}"
        raise ApiError(404, f"no {what}; submit {{\"kind\": \"evaluate\", \"run_id\": {run_id}}}",
                       "eval_id" if eval_id else "run_id")
    return ev


@router.get("/{run_id}/evaluation", response_model=EvaluationPublic, responses=CACHED)
def get_evaluation(storage: StorageDep, run_id: Id, request: Request, response: Response, eval_id: EvalId = None,
                   trial: Annotated[IntIn(0, 99_999), Query(
                       description="only this trial's rows (the team's and each baseline's; none beyond the "
                                   "last trial); `protocol.trials` still counts every trial")] = None):
    """Per-trial results of the team and of the baselines on the same trials, and their summaries.
    With `trial`, only that trial's rows: what the replay view reads (the count is `protocol.trials`).
    A finished run's has an ETag (304 when it is unchanged)."""
    tag = caching.run_tag(request, get_or_404(storage, run_id))
    caching.check(request, tag, response)
    ev = _evaluation(storage, run_id, eval_id, trial)
    trials = ev["trials"]
    return {"run_id": run_id, "eval_id": ev["id"], "job_id": ev["job_id"], "protocol": ev["protocol"],
            "summary": ev["summary"], "code_version": ev["code_version"], "created_at": iso(ev["created_at"]),
            "trials": trials.get("team", []), "baseline_trials": {k: v for k, v in trials.items() if k != "team"}}


@router.get("/{run_id}/evaluation.csv", responses=CACHED, response_class=Response)
def get_evaluation_csv(storage: StorageDep, run_id: Id, request: Request, eval_id: EvalId = None):
    """One row per trial and policy: policy (team or a baseline), trial, score, completion_step, failed,
    completion_score (the score with system_w = 0; empty for evaluations stored before it was recorded)."""
    tag = caching.run_tag(request, get_or_404(storage, run_id))
    caching.check(request, tag)
    ev = _evaluation(storage, run_id, eval_id)
    order = ["team", *sorted(k for k in ev["trials"] if k != "team")]
    rows = [{"policy": p, **r} for p in order for r in ev["trials"].get(p, [])]
    return caching.mark(csv_response(rows, f"htlab-run{run_id}-eval{ev['id']}-trials.csv",
                                     ["policy", "trial", "score", "completion_step", "failed", "completion_score"]),
                        tag)
