"""A `search` job: a design search over team compositions (core.experiments.search).

Stage one (every admissible composition's potential and planner) runs here, or wherever the executor's `potentials`
puts it (as pieces on the local workers, as Ray tasks), reporting progress. Stage two's
successive-halving rungs are planned one at a time, since a rung's candidates are the best of the
one before: each rung's runs are added to the job (ctx.add_runs), set as the plan's units, and
trained through `units` (run_units here; the Ray driver's farm_units places them as tasks), their
evaluations read back from storage. A requeued job plans the same rungs again (stage one and the
evaluations it already stored give the same decisions) and reuses its runs by label, so their
checkpoints and evaluations carry over. The summary is saved like a study's (ctx.save_study).
"""

from __future__ import annotations

from core.experiments import search
from core.experiments.search_space import SearchSpace

from .context import JobContext
from .units import eval_to_dict, run_units, trial_results

STAGE_ONE_SHARE = 0.1  # of the progress bar; the rungs share the rest by their episodes


class _Scaled:
    """The job's context with progress mapped into [lo, hi] (a rung's share of the bar) and the episodes of
    the earlier rungs added to the rung's own count (the job's episodes_total holds every rung added)."""

    def __init__(self, ctx: JobContext, lo: float, hi: float, episodes_before: int):
        self._ctx, self._lo, self._hi, self._before = ctx, lo, hi, episodes_before

    def __getattr__(self, name):
        return getattr(self._ctx, name)

    def progress(self, fraction: float, **kw) -> None:
        if kw.get("episodes_done") is not None:
            kw["episodes_done"] += self._before
        self._ctx.progress(self._lo + (self._hi - self._lo) * min(1.0, fraction), **kw)


def _run(cfg, label: str, tags: list[str]) -> dict:
    from ..versioning import code_version

    return {"label": label, "preset": cfg.preset, "tags": list(tags), "config": cfg.to_dict(), "seed": cfg.seed,
            "code_version": code_version(), "episodes_total": cfg.episodes}


class Rungs:
    """Stage two's TrainFn over the job's units; remembers each candidate's run ids per rung."""

    def __init__(self, ctx: JobContext, space: SearchSpace, units, tags: list[str]):
        self.ctx, self.space, self.units, self.tags = ctx, space, units, tags
        self.runs: dict = {}
        self.episodes_before = 0  # trained by the earlier rungs
        budgets = space.rung_budgets()
        cands = space.top + space.random
        sizes = [max(1, cands // space.eta**r) for r in range(len(budgets))]
        work = [n * s * e for n, (s, e) in zip(sizes, budgets, strict=True)]
        edges = [0.0]
        for w in work:
            edges.append(edges[-1] + w / sum(work))
        self.share = [(STAGE_ONE_SHARE + (0.999 - STAGE_ONE_SHARE) * a, STAGE_ONE_SHARE + (0.999 - STAGE_ONE_SHARE) * b)
                      for a, b in zip(edges, edges[1:], strict=False)]

    def __call__(self, r: int, seeds: int, episodes: int, comps):
        ctx = self.ctx
        configs, labels, _ = search.rung_configs(self.space, r, seeds, episodes, comps)
        have = {ctx.run(rid)["label"]: rid for rid in ctx.job["run_ids"]}
        new = [(lab, cfg) for lab, cfg in zip(labels, configs, strict=True) if lab not in have]
        if new:
            ids = ctx.add_runs([_run(cfg, lab, self.tags) for lab, cfg in new])
            have.update({lab: rid for (lab, _), rid in zip(new, ids, strict=True)})
        rids = [have[lab] for lab in labels]
        ctx.job["plan"]["units"] = [{"runs": rids, "eval": eval_to_dict(search.eval_config(self.space))}]
        eval_ids = self.units(_Scaled(ctx, *self.share[min(r, len(self.share) - 1)], self.episodes_before))
        self.episodes_before += sum(c.episodes for c in configs)
        by_label = dict(zip(labels, rids, strict=True))
        out = {}
        for c in comps:
            ids = [by_label[lab] for lab in search.rung_labels(r, c, seeds)]
            self.runs.setdefault(c, []).append(ids)
            out[c] = [trial_results(ctx.load_evaluation(rid, eval_ids[rid])["trials"]["team"]) for rid in ids]
        return out


def solve_piece(ctx) -> list[dict]:
    """A stage-one piece (server/jobs/piece_context.py): the potential and planner of each of its compositions
    (search.Scorer), in order, its count posted after each."""
    spec = ctx.spec["potentials"]
    pot = search.Scorer(SearchSpace.from_dict(spec["space"]))
    out = []
    for k, comp in enumerate(spec["comps"]):
        ctx.check_stop()
        with ctx.interruptible():  # an exact solve of 4 houses takes seconds: a cancel need not wait for it
            out.append(pot(tuple(tuple(a) for a in comp)))
        ctx.solved(k + 1)
    return out


def run(ctx: JobContext, units=run_units, potentials=None) -> dict:
    """`units(ctx) -> {run_id: eval_id}` trains and evaluates the plan's units, and `potentials(space, comps,
    on_progress, check_stop) -> [{"potential", "planner"} of each]` computes stage one: in this process by default, as
    pieces on every local worker (server/executors/farm.py) or as Ray tasks (server/executors/ray/driver.py);
    the decisions are the same code."""
    space = SearchSpace.from_dict(ctx.job["plan"]["space"])

    def on_potential(k: int, n: int) -> None:
        ctx.progress(STAGE_ONE_SHARE * k / max(1, n), phase="potential")

    solve = None if potentials is None else (lambda comps: potentials(space, comps, on_potential, ctx.check_stop))
    rows, info = search.stage_one(space, on_potential, ctx.check_stop, solve=solve)
    selected = search.select(space, rows)
    rungs = Rungs(ctx, space, units, list(ctx.job["request"].get("tags", [])))
    history = search.halving(space, [c for c, _ in selected], rungs)
    ctx.progress(0.999, phase="summarizing")
    summary = search.results(space, rows, selected, history, info, rungs.runs)
    ctx.save_study("search", False, summary)
    best = next((t for t in summary["ranked"] if t["rank"] == summary["best"]), None)
    return {"search": "search", "admissible": info["admissible"], "ranked": info["ranked"],
            "trained": sum(1 for t in summary["ranked"] if t["stage"]), "best": best and best["label"]}
