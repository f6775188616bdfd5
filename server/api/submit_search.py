"""Planning a design search in the web process: the space read and checked, what it would train.

submit.py's `search` branch calls `submit_search`; POST /api/searches/preview calls `preview`.
Counting the admissible compositions is cheap (enumeration with the budget's pruning, capped);
the potentials are the job's stage one, not computed here.
"""

from __future__ import annotations

from core.evaluation.evaluate import eval_params
from core.experiments import search
from core.experiments.search_space import SearchSpace
from core.potential import exact as potential
from core.spec.specs import SpecError
from storage import Storage

from ..settings import Settings
from . import limits
from .errors import ApiError
from .schemas.search import SearchSpaceIn


def read_space(body: SearchSpaceIn) -> SearchSpace:
    try:
        return SearchSpace.from_dict(body.space_dict())
    except SpecError as e:
        raise ApiError.from_spec(e) from None


def preview(space: SearchSpace) -> dict:
    count = space.count(space.enumerate_max)
    sampled = count > space.enumerate_max
    budgets = space.rung_budgets()
    cands = min(space.top + space.random, space.samples if sampled else count)
    sizes = [max(1, cands // space.eta**r) for r in range(len(budgets))]
    comp = next(space.enumerate())
    fits = potential.Problem(eval_params(space.scenario, [space.team(comp)], search.eval_config(space))).fits()
    return {"admissible": None if sampled else count, "admissible_more_than": space.enumerate_max if sampled else None,
            "mode": "sampled" if sampled else "enumerated", "ranked": space.samples if sampled else count,
            "free": space.free, "types": len(space.types), "varied": list(space.varied),
            "potential": "exact" if fits else "heuristic", "candidates": cands,
            "rungs": [{"rung": r, "seeds": s, "episodes": e, "candidates": n}
                      for r, ((s, e), n) in enumerate(zip(budgets, sizes, strict=True))],
            "episodes_most": sum(n * s * e for (s, e), n in zip(budgets, sizes, strict=True)),
            "space": space.to_dict()}


def check(space: SearchSpace, plan: dict) -> None:
    """The server's work bounds: the last rung's run (episodes x horizon, replay), its evaluation, the sum."""
    try:
        configs, _, _ = search.rung_configs(space, 0, 1, space.episodes, [next(space.enumerate())])
        limits.check_config(configs[0])
        limits.check_eval(search.eval_config(space), space.scenario, space.team_size,
                          plan["candidates"] * space.seeds)
        limits.check_episodes(plan["episodes_most"], "episodes")
    except SpecError as e:
        raise ApiError.from_spec(e, strip="config") from None


def submit_search(storage: Storage, settings: Settings, body) -> dict:
    space = read_space(body)
    plan = preview(space)
    check(space, plan)
    return storage.create_job("search", body.model_dump(exclude_none=True),
                              plan={"space": space.to_dict(), "units": [], "preview": {
                                  k: plan[k] for k in ("admissible", "mode", "candidates", "episodes_most")}},
                              runs_new=[], episodes_total=0, max_attempts=settings.max_attempts)
