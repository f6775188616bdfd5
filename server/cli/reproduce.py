"""`htlab reproduce`: run the paper's studies and write the report beside the claims."""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import threading
import time
from pathlib import Path

from core.learning.config import ALGORITHMS, LEARNERS
from core.spec.specs import SpecError
from core.studies import catalog as studies
from core.studies import robustness
from core.studies import variants as study_variants

from ..progress import Progress
from ..report import write_report
from ..versioning import code_version
from .kept_runs import DIR, KeptRuns
from .workers import add_workers, workers
from .workers import run as run_workers


def add_parser(sub):
    p = sub.add_parser("reproduce", help="reproduce the paper's figures and check its claims")
    mode = p.add_mutually_exclusive_group()
    mode.add_argument("--quick", action="store_true", help="fewer episodes, seeds and trials (minutes)")
    mode.add_argument("--full", action="store_true", help="the paper's evaluation counts (the default)")
    p.add_argument("--only", help=f"comma-separated studies among {','.join(studies.STUDIES)}")
    p.add_argument("--episodes", type=int, help="override training episodes per run")
    p.add_argument("--seeds", type=int, help="override seeds per variant")
    p.add_argument("--trials", type=int, help="override evaluation trials per run")
    p.add_argument("--learner", choices=ALGORITHMS, default="paper",
                   help="the learner every study trains (default paper: the paper's Algorithm 1; docs/model.md)")
    p.add_argument("--variants", help="comma-separated modelling variants to run every study under as well, "
                   f"among {','.join(study_variants.available())}: adds the robustness table")
    p.add_argument("--executor", choices=["local", "ray"], default="local")
    p.add_argument("--ray-address", help="Ray cluster address (with --executor ray)")
    add_workers(p, " for the local executor")
    p.add_argument("--variant", help="run the studies under this one modelling variant instead of the "
                   "defaults (runs of several variants side by side: --merge builds their robustness table)")
    p.add_argument("--merge", help="comma-separated output directories of earlier runs (of different studies, "
                   "e.g. run side by side with --only): one report of them all; nothing is trained")
    p.add_argument("--out", type=Path, required=True)
    p.set_defaults(func=run)
    return p


def machine() -> str:
    return f"{platform.machine()} {os.cpu_count()} cores, {platform.python_implementation()} " \
           f"{platform.python_version()}"


def selected(only: str | None) -> list[str]:
    names = list(studies.STUDIES) if not only else [s.strip() for s in only.split(",") if s.strip()]
    bad = [n for n in names if n not in studies.STUDIES]
    if bad:
        raise SystemExit(f"htlab reproduce: --only: unknown study {bad[0]!r}; known: {', '.join(studies.STUDIES)}")
    return names


def run(args: argparse.Namespace) -> int:
    if args.merge:
        results = merge([json.loads((Path(d.strip()) / "results.json").read_text())
                         for d in args.merge.split(",") if d.strip()])
        write_report(results, args.out)
        print(f"merged {len(results['meta']['parts'])} runs into {args.out}/report.html")
        return 0
    names = selected(args.only)
    quick = bool(args.quick)
    try:
        variants = study_variants.parse(args.variants) if args.variants else None
        one = study_variants.parse([args.variant])[-1] if args.variant else study_variants.DEFAULT
    except SpecError as e:
        raise SystemExit(f"htlab reproduce: {e}") from None
    if variants and one != study_variants.DEFAULT:
        raise SystemExit("htlab reproduce: --variant and --variants do not go together")
    kw = {"episodes": args.episodes, "seeds": args.seeds, "trials": args.trials, "learner": LEARNERS[args.learner]}
    plans = {n: robustness.plan(n, quick, variants=variants, **kw) if variants
             else studies.plan(n, quick, variant=one, **kw) for n in names}
    # Studies with identical runs (Fig. 7 and 8 share theirs) are trained once.
    unique: dict[tuple, str] = {}
    for n, p in plans.items():
        unique.setdefault(plan_key(p), n)
    trained = list(unique.values())
    # Runs an earlier try of this command finished are kept in OUT/runs: only the rest is trained.
    kept = KeptRuns(args.out, code_version())
    have, rest = {}, {}
    for n in trained:
        have[n], rest[n] = kept.split(plans[n])
    todo = [n for n in trained if rest[n] is not None]
    n_kept = sum(len(h) for h in have.values())
    if n_kept:
        print(f"htlab reproduce: resuming: {n_kept} of {sum(len(plans[n].items) for n in trained)} runs were "
              f"kept in {args.out / DIR} by an earlier try (delete it to train them again)", file=sys.stderr)
    total = sum(rest[n].total_episodes for n in todo)
    w = workers_of(args)
    bar = Progress(total, f"reproduce ({'quick' if quick else 'full'}"
                          f"{f', {w} worker processes' if w and w > 1 else ''})")
    t0, started = time.monotonic(), time.time()
    load0 = os.getloadavg()
    pieces: list[dict] = []  # local worker processes: what each piece took
    runner = executor(args, pieces)
    last = [0]

    def progress(done, _total):
        bar.update(done - last[0])
        last[0] = done

    warm = references_beside(list(plans.values())) if w and w > 1 else None
    try:
        got = dict(zip(todo, runner([rest[n] for n in todo], progress,
                                    lambda i, r: kept.keep(rest[todo[i]].name, r)), strict=True))
    except BaseException:  # a crash or Ctrl-C: say what is not lost
        if kept.saved + n_kept:
            print(f"htlab reproduce: {kept.saved + n_kept} finished runs are kept in {args.out / DIR}: the same "
                  "command again resumes from them", file=sys.stderr)
        raise
    cache = {}
    for key, n in unique.items():
        both = {**have[n], **got.get(n, {})}
        cache[key] = {lab: both[lab] for g in plans[n].groups for lab in g.labels}
    if warm is not None:
        warm.join()
    results = {"claims": [], "studies": {}}
    tables = []
    for n in names:
        s = plans[n].summary(cache[plan_key(plans[n])])
        results["studies"].update(s["studies"])
        results["claims"].extend(s["claims"])
        if s.get("robustness"):
            tables.append(s["robustness"])
    bar.close()
    results["claims"].sort(key=lambda c: int(c["id"][1:]))
    if variants:
        results["robustness"] = robustness.merge(tables)
    results["meta"] = {"quick": quick, "code_version": code_version(), "elapsed_s": time.monotonic() - t0,
                       "started_at": started, "finished_at": time.time(),
                       "machine": machine(), "executor": args.executor, "workers": w, "studies": names,
                       "variants": variants or [one], "variant": one, "pieces": pieces, "learner": args.learner,
                       "kept_runs": n_kept,  # runs an earlier, cut-off try of this command had finished
                       # the machine is shared: the 1-, 5- and 15-minute load averages when the run started and ended
                       "load": {"start": list(load0), "end": list(os.getloadavg())}}
    write_report(results, args.out)
    verdicts = [c.get("verdict", "agrees" if c["agrees"] else "contradicts") for c in results["claims"]]
    print(f"{verdicts.count('agrees')}/{len(verdicts)} claims agree, {verdicts.count('inconclusive')} "
          f"inconclusive; report in {args.out}/report.html "
          f"({results['meta']['elapsed_s']:.0f} s)", file=sys.stdout)
    for c in results["claims"]:
        print(f"  {c['id']}: {c.get('verdict', 'agrees' if c['agrees'] else 'contradicts')} - {c['note']}")
    return 0


def merge(parts: list[dict]) -> dict:
    """Runs of different studies as one: their studies, claims and robustness tables; the wall time from the
    first start to the last end (parts may have run side by side), each part's meta kept."""
    metas = [r["meta"] for r in parts]
    if len({m["quick"] for m in metas}) != 1:
        raise SystemExit("htlab reproduce: --merge: the runs mix --quick and --full")
    out: dict = {"claims": [], "studies": {}}
    by_variant: dict[str, list[dict]] = {}
    for r in parts:  # runs under one modelling variant (--variant) or another learner go to the robustness table
        row = row_of(r["meta"])
        if row != study_variants.DEFAULT:
            by_variant.setdefault(row, []).append(r)
    for r in (r for r in parts if row_of(r["meta"]) == study_variants.DEFAULT):
        clash = set(out["studies"]) & set(r["studies"])
        if clash:
            raise SystemExit(f"htlab reproduce: --merge: study {sorted(clash)[0]} is in more than one run")
        out["studies"].update(r["studies"])
        out["claims"] += r["claims"]
    out["claims"].sort(key=lambda c: int(c["id"][1:]))
    tables = [r["robustness"] for r in parts if r.get("robustness")]
    if tables and by_variant:
        raise SystemExit("htlab reproduce: --merge: runs with --variants and runs with --variant do not go together")
    if tables:
        out["robustness"] = robustness.merge(tables)
    if by_variant:
        joined = {v: {"studies": {k: s for r in rs for k, s in r["studies"].items()},
                      "claims": [c for r in rs for c in r["claims"]]} for v, rs in by_variant.items()}
        out["robustness"] = robustness.from_runs(out, joined)
    timed = all("started_at" in m for m in metas)
    wall = (max(m["finished_at"] for m in metas) - min(m["started_at"] for m in metas)) if timed else \
        sum(m["elapsed_s"] for m in metas)
    out["meta"] = {"quick": metas[0]["quick"], "code_version": " + ".join(dict.fromkeys(m["code_version"]
                                                                                      for m in metas)),
                   "elapsed_s": wall, "machine": metas[0]["machine"], "executor": metas[0].get("executor"),
                   "studies": list(dict.fromkeys(n for m in metas for n in m["studies"])), "parts": metas}
    return out


def row_of(meta: dict) -> str:
    """A run's row in the robustness table: "default", its modelling variant, or "learner=<name>" for a
    run of the default model under another learner than the paper's (runs before --learner: the paper's)."""
    variant, learner = meta.get("variant", study_variants.DEFAULT), meta.get("learner", "paper")
    if learner == "paper":
        return variant
    if variant != study_variants.DEFAULT:
        raise SystemExit("htlab reproduce: --merge: a run under both a variant and another learner has no row")
    return robustness.LEARNER + learner


def plan_key(p) -> tuple:
    return robustness.runs_key(p)


def references_beside(plans) -> threading.Thread:
    """The studies' references (studies.reference_of, memoised) in a thread of this process while the worker
    processes train, so the summaries find them ready. Only beside worker processes: in this process the
    reference's one-thread torch section would change the training's thread count under it."""
    def work() -> None:
        for p in plans:
            for sp in getattr(p, "plans", {p.name: p}).values():  # a robustness plan holds one per variant
                if isinstance(sp, studies.StudyPlan):
                    studies.reference_of(sp)

    t = threading.Thread(target=work, name="htlab-references", daemon=True)
    t.start()
    return t


def workers_of(args) -> int | None:
    return None if args.executor == "ray" else workers(args.workers)


def executor(args, pieces: list | None = None):
    """plans, progress(done, total), on_done(i, results) -> each plan's results: on Ray (one plan after the
    other, each spread over the cluster), on local worker processes (every plan's pieces sharing them), or in
    this process. `on_done` hears finished runs (reproduce keeps them: kept_runs.py)."""
    if args.executor == "ray":
        from ..executors.ray_study import run_plan_on_ray  # optional extra

        return lambda plans, progress, on_done: run_workers(plans, 1, progress, on_done=on_done,
                                                            one=lambda plan, pr: run_plan_on_ray(
                                                                plan, pr, address=args.ray_address))
    return lambda plans, progress, on_done: run_workers(plans, workers_of(args), progress, pieces,
                                                        one=studies.run, on_done=on_done)
