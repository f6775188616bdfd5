"""The paper's studies (Sec. III) as presets, and the claims each one tests.

A study is a set of variants (team / reward / scenario) x seeds, trained and
then evaluated under the study's protocol. `plan(name, quick)` lays the runs
out as a core.pipeline plan (`StudyPlan`); `run(plan)` trains and evaluates
them through the pipeline; `summarize` turns per-run results into per-variant
statistics and the study's claims, which are data on each study (`Claim`).
Values carry 95% confidence intervals: across seeds when there are at least 3
(seed-to-seed spread is the larger noise), else across trials, which the
claim's note says.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field, replace

import numpy as np

from . import pipeline, stats
from .evaluation import EvalConfig, TrialResults, mean_ci
from .learner import LearnerParams, TrainConfig, rolling
from .presets import DISASTER_RELIEF, DISASTER_RELIEF_AUX, NOISY_THETA, fig4_team, uniform_team
from .specs import ScenarioSpec, TeamSpec


@dataclass(frozen=True)
class Variant:
    label: str
    x: float | str  # the value on the study's x axis
    team: TeamSpec
    reward: str = "belief"


Check = Callable[[dict[str, dict], dict[str, list[list[dict]]]], tuple[dict, bool, str]]


@dataclass(frozen=True)
class Claim:
    """A claim of the paper a study tests. `check(stats, curves)` -> (values, agrees, note): `stats` per
    variant (variant_stats), `curves` per variant (one training curve per seed)."""

    id: str
    statement: str
    metric: str
    check: Check

    def evaluate(self, stats: dict[str, dict], curves: dict[str, list[list[dict]]]) -> dict:
        values, agrees, note = self.check(stats, curves)
        basis = next(iter(stats.values()))["ci_basis"]
        ci_note = "" if basis == "seeds" else " CIs cover trial noise only (fewer than 3 seeds)."
        return {"id": self.id, "statement": self.statement, "metric": self.metric, "values": values,
                "agrees": bool(agrees), "note": note + ci_note}


@dataclass(frozen=True)
class StudySpec:
    name: str
    title: str
    figure: str
    x_label: str
    scenario: ScenarioSpec
    variants: tuple[Variant, ...]
    eval: EvalConfig
    claims: tuple[Claim, ...] = ()
    full: dict = field(default_factory=dict)  # episodes, seeds, trials of the full run
    quick: dict = field(default_factory=dict)


StudyGroup = pipeline.Group  # labels "<variant>/s<seed>", one per config


@dataclass(frozen=True, kw_only=True)
class StudyPlan(pipeline.Plan):
    quick: bool
    spec: StudySpec
    episodes: int
    seeds: int
    trials: int

    def summary(self, results: dict[str, dict]) -> dict:
        return summarize(self.name, self, results)


FULL = {"episodes": 3000, "seeds": 5}
BASELINES_SHOWN = ("stay", "random", "optimum")  # optimum: the potential
QUICK = {"episodes": 800, "seeds": 2}
U_LEVELS = {"low": 0.01, "medium": 0.1, "high": 1.0}
FIG5B_THETAS = (0.5, 1.0, 2.0, 5.0, 10.0, 20.0, 50.0)
FIG5B_NOISY = 2  # agents made noisy in Fig. 5b (the middle of Fig. 5a's sweep)
FIG6_BTH = (0.1, 0.3, 0.5, 0.7, 0.9, 0.99)


def _fig4(noisy: bool) -> tuple[Variant, ...]:
    return tuple(Variant(f"nh{n}", n, fig4_team(n, noisy)) for n in range(4))


def _noisy_team(n_noisy: int, theta: float, n: int = 4) -> TeamSpec:
    t = uniform_team(n)
    agents = tuple(replace(a, theta=theta if i < n_noisy else None) for i, a in enumerate(t.agents))
    return TeamSpec(agents, name=f"{n_noisy}-noisy-theta{theta:g}").validate()


# ---------------------------------------------------------------- claims, declared on each study below

def best_is(target: str) -> Check:
    def check(stats, curves):
        best, how = _best(stats)
        return _scores(stats), best == target, f"best: {best}, {how}."
    return check


def best_and_later_onset(target: str, late: tuple[str, ...], early: tuple[str, ...]) -> Check:
    """`target` best, and the `late` teams' mean onset after every `early` team's."""
    def check(stats, curves):
        best, how = _best(stats)
        top = max(rolling([r["system_score"] for r in c], 20)[0].max() for cs in curves.values() for c in cs)
        thr = 0.5 * top
        onset = {k: [onset_episode(c, thr) for c in cs] for k, cs in curves.items()}
        horizon_ep = max(len(c) for cs in curves.values() for c in cs)
        mean_on = {k: float(np.mean([o if o is not None else horizon_ep for o in v])) for k, v in onset.items()}
        later = min(mean_on[k] for k in late) > max(mean_on[k] for k in early)
        return ({"score": _scores(stats), "onset_episode": mean_on}, best == target and later,
                f"best: {best}, {how}; homogeneous teams {'do' if later else 'do not'} start later "
                f"(onset threshold {thr:.3f}).")
    return check


def interior_best(stats, curves):
    """The best variant is neither the first nor the last of the sweep."""
    best, how = _best(stats)
    ends = {list(stats)[0], list(stats)[-1]}
    return _scores(stats), best not in ends, f"best: {best}, {how}."


def high_threshold_best(high: tuple[str, str], reference: str, prefix: str = "bth") -> Check:
    """One of `high` best, better than `reference`, and the score std falling with the threshold."""
    def check(stats, curves):
        best, how = _best(stats)
        bth = {k: v for k, v in stats.items() if k != reference}
        hi_best = best in high
        top_hi = max(stats[high[0]]["mean"], stats[high[1]]["mean"])
        beats_full = top_hi > stats[reference]["mean"]
        xs = [float(k[len(prefix):]) for k in bth]
        stds = [v["std"] for v in bth.values()]
        rho = float(np.corrcoef(np.argsort(np.argsort(xs)), np.argsort(np.argsort(stds)))[0, 1])
        return ({"score": _scores(stats), "std": {k: v["std"] for k, v in stats.items()}, "spearman_bth_std": rho},
                hi_best and beats_full and rho < 0,
                f"best: {best} ({how}); 0.9/0.99 {'beat' if beats_full else 'do not beat'} '{reference}'; "
                f"Spearman(b_th, std) = {rho:.2f}.")
    return check


def lowest_failure(target: str) -> Check:
    def check(stats, curves):
        order = sorted(stats, key=lambda k: stats[k]["failure_rate"])
        best = order[0]
        sep = stats[best]["failure_ci95"][1] < stats[order[1]]["failure_ci95"][0]
        return (_scores(stats, "failure_rate"), best == target,
                f"lowest: {best}, {'clearly' if sep else 'but its CI overlaps ' + order[1]}.")
    return check


SCORE = "mean discounted system score over evaluation trials"
AUX_SCORE = "mean discounted system score, auxiliary tasks active"
C1 = Claim("C1", "Fig. 4a: the heterogeneous team n_h = 1 has the best mean score.", SCORE, best_is("nh1"))
C2 = Claim("C2", "Fig. 4b: n_h = 1 is still best, and the homogeneous teams (n_h = 0, 3) start getting reward later "
           "in training.", "mean score; onset = first episode whose 20-episode rolling system score reaches half "
           "the best rolling score of any team", best_and_later_onset("nh1", ("nh0", "nh3"), ("nh1", "nh2")))
C3 = Claim("C3", "Fig. 5a: an interior number of noisy agents gives the best score.", AUX_SCORE, interior_best)
C4 = Claim("C4", "Fig. 5b: an interior theta gives the best score.", AUX_SCORE, interior_best)
C5 = Claim("C5", "Fig. 6: b_th 0.9 / 0.99 give the best score, better than training on the system reward, and "
           "larger b_th gives a smaller score std.", "mean and std of the discounted score, heavy initial demands",
           high_threshold_best(("bth0.9", "bth0.99"), "full"))
C6 = Claim("C6", "Fig. 8: a medium uniform prior u gives the lowest failure rate under a sudden event.",
           "failure rate (not all demands 0 by step 30; all fires to max at step 10)", lowest_failure("medium"))


def _specs() -> dict[str, StudySpec]:
    heavy = EvalConfig(trials=1000, heavy=True)
    sudden = EvalConfig(trials=1000, sudden_event=10, deadline=30)
    fig78 = tuple(Variant(k, k, uniform_team(3, u=v)) for k, v in U_LEVELS.items())
    specs = [
        StudySpec("fig4a", "Heterogeneity in capabilities, all agents rational", "Fig. 4a", "n_h",
                  DISASTER_RELIEF, _fig4(False), EvalConfig(trials=2000), (C1,)),
        StudySpec("fig4b", "Heterogeneity in capabilities and decision models (n_h agents noisy)", "Fig. 4b",
                  "n_h", DISASTER_RELIEF, _fig4(True), EvalConfig(trials=2000), (C2,)),
        StudySpec("fig5a", "Number of noisy decision-makers, with auxiliary tasks", "Fig. 5a", "noisy agents",
                  DISASTER_RELIEF_AUX,
                  tuple(Variant(f"noisy{m}", m, _noisy_team(m, NOISY_THETA)) for m in range(5)),
                  EvalConfig(trials=1000, auxiliary=True), (C3,)),
        StudySpec("fig5b", "Rationality theta of the noisy agents, with auxiliary tasks", "Fig. 5b", "theta",
                  DISASTER_RELIEF_AUX,
                  tuple(Variant(f"theta{th:g}", th, _noisy_team(FIG5B_NOISY, th)) for th in FIG5B_THETAS)
                  + (Variant("rational", "rational", _noisy_team(0, NOISY_THETA)),),
                  EvalConfig(trials=1000, auxiliary=True), (C4,)),
        StudySpec("fig6", "Belief reward threshold b_th against the system reward", "Fig. 6", "b_th",
                  DISASTER_RELIEF,
                  tuple(Variant(f"bth{b:g}", b, uniform_team(3, b_th=b)) for b in FIG6_BTH)
                  + (Variant("full", "full", uniform_team(3), reward="system"),),
                  heavy, (C5,)),
        StudySpec("fig7", "Uniform prior u: training curves, belief reward beside system reward", "Fig. 7", "u",
                  DISASTER_RELIEF, fig78, sudden),  # no claim of its own: the curves of Fig. 7
        StudySpec("fig8", "Uniform prior u: failure under a sudden event at step 10, deadline 30", "Fig. 8", "u",
                  DISASTER_RELIEF, fig78, sudden, (C6,)),
    ]
    return {s.name: s for s in specs}


STUDIES: dict[str, StudySpec] = _specs()


def plan(name: str, quick: bool = True, *, episodes: int | None = None, seeds: int | None = None,
         trials: int | None = None, learner: LearnerParams | None = None) -> StudyPlan:
    if name not in STUDIES:
        raise KeyError(f"study: unknown {name!r}; known: {', '.join(STUDIES)}")
    spec = STUDIES[name]
    base = QUICK if quick else FULL
    own = spec.quick if quick else spec.full
    episodes = episodes or own.get("episodes", base["episodes"])
    seeds = seeds or own.get("seeds", base["seeds"])
    trials = trials or (min(spec.eval.trials, 300) if quick else spec.eval.trials)
    lp = learner or LearnerParams()
    configs, labels, variants = [], [], []
    for v in spec.variants:
        for s in range(seeds):
            configs.append(TrainConfig(spec.scenario, v.team, episodes=episodes, seed=s, reward=v.reward,
                                       learner=lp, preset=f"{name}:{v.label}").validate())
            labels.append(f"{v.label}/s{s}")
            variants.append(v.label)
    # The trivial policies run on the same trials once per variant: the yardstick a learned team must beat.
    p = pipeline.make_plan(name, configs, replace(spec.eval, trials=trials), labels=labels, variants=variants,
                           baselines=BASELINES_SHOWN, baselines_once=True)
    return StudyPlan(p.name, p.groups, p.baselines, p.order, quick=quick, spec=spec, episodes=episodes,
                     seeds=seeds, trials=trials)


ProgressFn = pipeline.ProgressFn  # (episodes done, total)


def run(p: StudyPlan, on_progress: ProgressFn | None = None,
        should_stop: Callable[[], bool] | None = None) -> dict[str, dict]:
    """Train every group stacked, then evaluate all its runs in one batched call (core.pipeline.run)."""

    def check_stop() -> None:
        if should_stop and should_stop():
            raise InterruptedError("study stopped")

    return pipeline.run(p, on_progress, pipeline.Hooks(check_stop=check_stop))


# ---------------------------------------------------------------- statistics

def seed_ci(per_seed: list[float], pooled: np.ndarray) -> tuple[float, float, float, str]:
    """Mean with a 95% CI across seeds (t-interval) when there are >= 3, else across pooled trials."""
    m = float(np.mean(pooled))
    if len(per_seed) >= 3:
        ci = stats.t_interval(per_seed)
        # the seed means' mean is the pooled mean (equal trials per seed); its interval spans the seed spread
        return m, m - (ci.mean - ci.lo), m + (ci.hi - ci.mean), "seeds"
    _, _, lo, hi = mean_ci(pooled)
    return m, lo, hi, "trials"


def variant_stats(trials: list[TrialResults]) -> dict:
    score = np.concatenate([t.score for t in trials])
    comp = np.concatenate([t.completion_step for t in trials])
    failed = np.concatenate([t.failed for t in trials])
    m, lo, hi, basis = seed_ci([float(t.score.mean()) for t in trials], score)
    fr, flo, fhi, _ = seed_ci([float(t.failed.mean()) for t in trials], failed.astype(float))
    if len(trials) < 3:  # pooled trials: a proportion's interval is Wilson's, never a normal one
        w = stats.proportion(failed)
        flo, fhi = w.lo, w.hi
    done = comp >= 0
    cm = float(comp[done].mean()) if done.any() else None
    cs = float(comp[done].std(ddof=1)) if done.sum() > 1 else None
    per_seed_std = [float(t.score.std(ddof=1)) for t in trials]
    sd, sdlo, sdhi, _ = seed_ci(per_seed_std, np.array(per_seed_std))
    return {
        "mean": m, "ci95": [lo, hi], "ci_basis": basis, "std": float(score.std(ddof=1)),
        "std_ci95": [sdlo, sdhi] if len(trials) >= 3 else None,
        "failure_rate": fr, "failure_ci95": [max(0.0, flo), min(1.0, fhi)],
        "completion_step_mean": cm, "completion_step_std": cs, "completed": float(done.mean()),
        "seeds": len(trials), "trials": int(len(score)),
        "seed_means": [float(t.score.mean()) for t in trials],
    }


def histogram(scores: np.ndarray, bins: int = 30, lo: float | None = None, hi: float | None = None) -> dict:
    counts, edges = np.histogram(scores, bins=bins, range=(lo, hi) if lo is not None else None)
    return {"counts": counts.tolist(), "edges": edges.tolist()}


def curve_band(curves: list[list[dict]], key: str, points: int = 150, window: int = 20) -> dict:
    """Rolling mean per seed, then mean and std across seeds, downsampled to <= `points`."""
    rolled = np.stack([rolling([r[key] for r in c], window)[0] for c in curves])
    idx = np.unique(np.linspace(0, rolled.shape[1] - 1, min(points, rolled.shape[1])).astype(int))
    return {"episode": idx.tolist(), "mean": rolled.mean(0)[idx].tolist(), "std": rolled.std(0)[idx].tolist()}


def onset_episode(curve: list[dict], threshold: float, key: str = "system_score", window: int = 20) -> int | None:
    """First episode whose rolling mean reaches `threshold`: when a team "starts getting reward"."""
    m, _ = rolling([r[key] for r in curve], window)
    hit = np.nonzero(m >= threshold)[0]
    return int(hit[0]) if len(hit) else None


def _best(stats: dict[str, dict]) -> tuple[str, str]:
    order = sorted(stats, key=lambda k: stats[k]["mean"], reverse=True)
    best, second = order[0], order[1]
    sep = stats[best]["ci95"][0] > stats[second]["ci95"][1]
    return best, ("clearly" if sep else "but its 95% CI overlaps the runner-up " + second)


def _scores(stats: dict[str, dict], key: str = "mean") -> dict:
    return {k: {"mean": v[key], "ci95": v["ci95" if key == "mean" else "failure_ci95"]} for k, v in stats.items()}


def summarize(name: str, p: StudyPlan, results: dict[str, dict]) -> dict:
    spec = p.spec
    by_variant = p.by_variant()
    stats = {v: variant_stats([results[lab]["trials"] for lab in labs]) for v, labs in by_variant.items()}
    curves = {v: [results[lab]["curve"] for lab in labs] for v, labs in by_variant.items()}
    all_scores = np.concatenate([results[lab]["trials"].score for labs in by_variant.values() for lab in labs])
    lo, hi = float(all_scores.min()), float(all_scores.max()) + 1e-9
    variants = []
    for v in spec.variants:
        labs = by_variant[v.label]
        pooled = np.concatenate([results[lab]["trials"].score for lab in labs])
        variants.append({
            "label": v.label, "x": v.x, "reward": v.reward, "team": _team_brief(v.team),
            **stats[v.label],
            **pipeline.beside(results, labs, stats[v.label]["mean"]),  # baselines (and potential, if evaluated)
            "histogram": histogram(pooled, 30, lo, hi),
            "curve": {"system_score": curve_band(curves[v.label], "system_score"),
                      "belief_reward": curve_band(curves[v.label], "belief_reward")},
        })
    study = {
        "name": name, "title": spec.title, "figure": spec.figure, "x_label": spec.x_label, "quick": p.quick,
        "episodes": p.episodes, "seeds": p.seeds, "trials": p.trials,
        "protocol": {k: getattr(p.groups[0].eval, k) for k in ("trials", "heavy", "auxiliary", "sudden_event",
                                                                "deadline")},
        "scenario": spec.scenario.name, "variants": variants,
    }
    return {"studies": {name: study}, "claims": [c.evaluate(stats, curves) for c in spec.claims]}


def _team_brief(t: TeamSpec) -> list[dict]:
    return [{"fire": a.fire, "rescue": a.rescue, "sensing": a.sensing, "comm": a.comm, "theta": a.theta,
             "b_th": a.b_th, "u": a.u, "w": a.w} for a in t.agents]


def run_study(name: str, quick: bool = True, on_progress: ProgressFn | None = None, **plan_kw) -> dict:
    p = plan(name, quick, **plan_kw)
    return summarize(name, p, run(p, on_progress))
