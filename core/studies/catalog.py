"""The paper's studies (Sec. III) as presets, and the claims each one tests.

A study is a set of variants (team / reward / scenario) x seeds, trained and then evaluated under the
study's protocol beside the baselines. `plan(name, quick)` lays the runs out as a core.experiments.pipeline
plan (`StudyPlan`); `run(plan)` trains and evaluates them through the pipeline; `summarize` turns per-run
results into per-variant statistics and the study's claims, which are data on each study (`Claim`).
Values carry 95% confidence intervals: across seeds when there are at least 3
(seed-to-seed spread is the larger noise), else across trials, which the
claim's note says. Every claim's `verdict` is three-valued: `agrees` or
`contradicts` when the deciding comparison is separated beyond those CIs, else
`inconclusive` (a claim of several parts: contradicts if any part does, agrees
if all do); `agrees` (bool) is kept beside it: the point estimates' answer.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field, replace

import numpy as np

from core.evaluation.evaluate import EvalConfig
from core.experiments import pipeline
from core.learning.config import LearnerParams, TrainConfig
from core.spec.presets import DISASTER_RELIEF, DISASTER_RELIEF_AUX, NOISY_THETA, fig4_team, uniform_team
from core.spec.specs import ScenarioSpec, TeamSpec
from core.stats import rank_correlation
from core.studies import variants as study_variants
from core.studies.claims import (  # noqa: F401  (onsets and their constants are read from here too)
    ONSET_EXPLORE,
    ONSET_WINDOW,
    curve_band,
    histogram,
    leave_one_seed_out,
    onset_episode,
    onset_threshold,
    onsets,
    seed_ci,
    variant_stats,
)
from core.studies.reference import study_reference


@dataclass(frozen=True)
class Variant:
    label: str
    x: float | str  # the value on the study's x axis
    team: TeamSpec
    reward: str = "belief"  # training reward: belief | system | completion (system reward, system_w = 0)
    same_as: str | None = None  # the same team as that variant: trained once, shown twice with a note


Check = Callable[[dict[str, dict], dict[str, list[list[dict]]]], tuple[dict, bool, str, str]]
VERDICTS = ("agrees", "contradicts", "inconclusive")


@dataclass(frozen=True)
class Claim:
    """A claim of the paper a study tests. `check(stats, curves)` -> (values, agrees, verdict, note):
    `stats` per variant (variant_stats), `curves` per variant (one training curve per seed)."""

    id: str
    statement: str
    metric: str
    check: Check

    def evaluate(self, stats: dict[str, dict], curves: dict[str, list[list[dict]]]) -> dict:
        values, agrees, verdict, note = self.check(stats, curves)
        basis = next(iter(stats.values()))["ci_basis"]
        ci_note = "" if basis == "seeds" else " CIs cover trial noise only (fewer than 3 seeds)."
        return {"id": self.id, "statement": self.statement, "metric": self.metric, "values": values,
                "agrees": bool(agrees), "verdict": verdict, "note": note + ci_note}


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
    variant: str = study_variants.DEFAULT  # the modelling variant (core.studies.variants) the runs use
    scenario: ScenarioSpec | None = None  # the scenario under that variant

    def summary(self, results: dict[str, dict]) -> dict:
        return summarize(self.name, self, results)


FULL = {"episodes": 3000, "seeds": 5}
BASELINES_SHOWN = ("stay", "random", "optimum", "planner")  # the potential knows the state; the planner, a belief
QUICK = {"episodes": 800, "seeds": 2}
U_LEVELS = {"none": 0.0, "low": 0.01, "medium": 0.1, "high": 1.0}  # none: past experience only
FIG5B_THETAS = (0.5, 1.0, 2.0, 5.0, 10.0, 20.0, 50.0)
FIG5B_NOISY = 2  # agents made noisy in Fig. 5b (the middle of Fig. 5a's sweep)
FIG6_BTH = (0.1, 0.3, 0.5, 0.7, 0.9, 0.99)
# Fig. 5 on a horizon its reference can complete (docs/model.md, "Scenarios a team can complete"): the first
# of the candidates stated beforehand that meets the criterion; the paper's 30 steps are variant `fig5-h30`.
FIG5_SCENARIO = replace(DISASTER_RELIEF_AUX, horizon=90, name="disaster-relief-aux-h90").validate()


def _fig4(noisy: bool) -> tuple[Variant, ...]:
    # all rational, n_h = 0 and n_h = 3 are the same team (FIG4_CAPS): trained once
    return tuple(Variant(f"nh{n}", n, fig4_team(n, noisy), same_as="nh0" if n == 3 and not noisy else None)
                 for n in range(4))


def _noisy_team(n_noisy: int, theta: float, n: int = 4) -> TeamSpec:
    t = uniform_team(n)
    agents = tuple(replace(a, theta=theta if i < n_noisy else None) for i, a in enumerate(t.agents))
    return TeamSpec(agents, name=f"{n_noisy}-noisy-theta{theta:g}").validate()


# ---------------------------------------------------------------- claims, declared on each study below

def separated(a: list[float] | None, b: list[float] | None) -> bool:
    """Two 95% intervals that do not overlap (a missing interval decides nothing)."""
    if a is None or b is None or not all(np.isfinite(a + b)):
        return False
    return a[0] > b[1] or b[0] > a[1]


def verdict(agrees: bool, decided: bool) -> str:
    return ("agrees" if agrees else "contradicts") if decided else "inconclusive"


def all_of(verdicts: list[str]) -> str:
    """A claim of several parts: contradicts if any part does, agrees if all do, else inconclusive."""
    if "contradicts" in verdicts:
        return "contradicts"
    return "agrees" if all(v == "agrees" for v in verdicts) else "inconclusive"


def best_within(stats: dict[str, dict], inside, among=None, key: str = "mean") -> tuple[bool, str, str]:
    """Is the best of `inside` better than the best of the rest of `among` (default all)? The deciding
    comparison is those two; -> (agrees, verdict, note). Failure rates: lower is better."""
    among = [k for k in (among or stats)]
    ci = "ci95" if key == "mean" else "failure_ci95"
    sign = 1.0 if key == "mean" else -1.0
    order = sorted(among, key=lambda k: sign * stats[k][key], reverse=True)
    a = next(k for k in order if k in inside)
    b = next(k for k in order if k not in inside)
    agrees = order[0] in inside
    decided = separated(stats[a][ci], stats[b][ci])
    how = "clearly" if decided else "but their 95% CIs overlap"
    return agrees, verdict(agrees, decided), f"{order[0]} ahead of {b if agrees else a}, {how}"


def best_is(target: str) -> Check:
    def check(stats, curves):
        ok, v, how = best_within(stats, {target})
        return _scores(stats), ok, v, f"best of {target} vs the rest: {how}."
    return check


def later_onset(on: dict[str, dict], late: tuple[str, ...], early: tuple[str, ...]) -> tuple[bool, str]:
    """Every `late` team's mean onset after every `early` team's; decided on the earliest late team against
    the latest early team."""
    a = min(late, key=lambda k: on[k]["mean"])
    b = max(early, key=lambda k: on[k]["mean"])
    agrees = on[a]["mean"] > on[b]["mean"]
    return agrees, verdict(agrees, separated(on[a]["ci95"], on[b]["ci95"]))


def best_and_later_onset(target: str, late: tuple[str, ...], early: tuple[str, ...]) -> Check:
    """`target` best, and the `late` teams start getting (belief) reward after every `early` team."""
    def check(stats, curves):
        ok_best, v_best, how = best_within(stats, {target})
        thr, rand, top = onset_threshold(curves)
        on = onsets(curves, thr)
        ok_late, v_late = later_onset(on, late, early)
        if top <= rand:  # no team learned above the random level: there is no onset to compare
            v_late = "inconclusive"
        return ({"score": _scores(stats), "onset_episode": {k: o["mean"] for k, o in on.items()},
                 "onset_ci95": {k: o["ci95"] for k, o in on.items()}, "onset_threshold": thr,
                 "random_level": rand},
                ok_best and ok_late, all_of([v_best, v_late]),
                f"best: {how}; homogeneous teams {'do' if ok_late else 'do not'} start later ({v_late}; "
                f"belief-reward onset threshold {thr:.3f}, halfway from the random level {rand:.3f} to the best "
                f"{top:.3f}).")
    return check


def interior_best(stats, curves):
    """The best variant is neither the first nor the last of the sweep (best interior vs best end)."""
    ends = {list(stats)[0], list(stats)[-1]}
    ok, v, how = best_within(stats, set(stats) - ends)
    return _scores(stats), ok, v, f"interior vs ends: {how}."


def high_threshold_best(high: tuple[str, str], reference: str, prefix: str = "bth") -> Check:
    """One of `high` best, better than `reference`, and the score std (per seed, then averaged) falling
    with the threshold (decided by Spearman's p < 0.05)."""
    def check(stats, curves):
        ok_hi, v_hi, how_hi = best_within(stats, set(high))
        ok_ref, v_ref, how_ref = best_within(stats, set(high), among=[*high, reference])
        bth = [k for k in stats if k != reference]
        rho, pval = rank_correlation([float(k[len(prefix):]) for k in bth], [stats[k]["std"] for k in bth])
        ok_sd = bool(rho < 0)
        v_sd = verdict(ok_sd, bool(np.isfinite(pval) and pval < 0.05))
        return ({"score": _scores(stats), "std": {k: v["std"] for k, v in stats.items()},
                 "std_ci95": {k: v["std_ci95"] for k, v in stats.items()},
                 "spearman_bth_std": rho, "spearman_p": pval},
                ok_hi and ok_ref and ok_sd, all_of([v_hi, v_ref, v_sd]),
                f"high b_th vs the rest: {how_hi} ({v_hi}); vs '{reference}': {how_ref} ({v_ref}); "
                f"Spearman(b_th, per-seed std) = {rho:.2f}, p = {pval:.2g} ({v_sd}).")
    return check


def lowest_failure(target: str) -> Check:
    def check(stats, curves):
        ok, v, how = best_within(stats, {target}, key="failure_rate")
        return _scores(stats, "failure_rate"), ok, v, f"lowest failure, {target} vs the rest: {how}."
    return check


SCORE = "mean discounted system score over evaluation trials"
AUX_SCORE = "mean discounted system score, auxiliary tasks active"
C1 = Claim("C1", "Fig. 4a: the heterogeneous team n_h = 1 has the best mean score.", SCORE, best_is("nh1"))
C2 = Claim("C2", "Fig. 4b: n_h = 1 is still best, and the homogeneous teams (n_h = 0, 3) start getting reward later "
           "in training.", "mean score; onset = first episode whose 20-episode rolling belief reward reaches the "
           "threshold halfway from the random level (the highest team's mean over its first 20 episodes, epsilon ~ 1) "
           "to the best seed-mean rolling belief reward of any team",
           best_and_later_onset("nh1", ("nh0", "nh3"), ("nh1", "nh2")))
C3 = Claim("C3", "Fig. 5a: an interior number of noisy agents gives the best score.", AUX_SCORE, interior_best)
C4 = Claim("C4", "Fig. 5b: an interior theta gives the best score.", AUX_SCORE, interior_best)
C5 = Claim("C5", "Fig. 6: b_th 0.9 / 0.99 give the best score, better than training on the system reward, and "
           "larger b_th gives a smaller score std.", "mean and std (per seed, then averaged) of the discounted score, "
           "heavy initial demands; 'full' trains on the system reward on full completion (system_w = 0)",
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
                  FIG5_SCENARIO,
                  tuple(Variant(f"noisy{m}", m, _noisy_team(m, NOISY_THETA)) for m in range(5)),
                  EvalConfig(trials=1000, auxiliary=True), (C3,)),
        StudySpec("fig5b", "Rationality theta of the noisy agents, with auxiliary tasks", "Fig. 5b", "theta",
                  FIG5_SCENARIO,
                  tuple(Variant(f"theta{th:g}", th, _noisy_team(FIG5B_NOISY, th)) for th in FIG5B_THETAS)
                  + (Variant("rational", "rational", _noisy_team(0, NOISY_THETA)),),
                  EvalConfig(trials=1000, auxiliary=True), (C4,)),
        StudySpec("fig6", "Belief reward threshold b_th against the system reward", "Fig. 6", "b_th",
                  DISASTER_RELIEF,
                  tuple(Variant(f"bth{b:g}", b, uniform_team(3, b_th=b)) for b in FIG6_BTH)
                  + (Variant("full", "full", uniform_team(3), reward="completion"),),
                  heavy, (C5,)),
        StudySpec("fig7", "Uniform prior u: training curves, belief reward beside system reward", "Fig. 7", "u",
                  DISASTER_RELIEF, fig78, sudden),  # no claim of its own: the curves of Fig. 7
        StudySpec("fig8", "Uniform prior u: failure under a sudden event at step 10, deadline 30", "Fig. 8", "u",
                  DISASTER_RELIEF, fig78, sudden, (C6,)),
    ]
    return {s.name: s for s in specs}


STUDIES: dict[str, StudySpec] = _specs()


def plan(name: str, quick: bool = True, *, episodes: int | None = None, seeds: int | None = None,
         trials: int | None = None, learner: LearnerParams | None = None,
         variant: str = study_variants.DEFAULT) -> StudyPlan:
    """The study's runs; under a modelling `variant` (core.studies.variants) on the scenario it gives."""
    if name not in STUDIES:
        raise KeyError(f"study: unknown {name!r}; known: {', '.join(STUDIES)}")
    spec = STUDIES[name]
    scenario = study_variants.scenario_for(variant, name, spec.scenario, [v.team for v in spec.variants])
    base = QUICK if quick else FULL
    own = spec.quick if quick else spec.full
    episodes = episodes or own.get("episodes", base["episodes"])
    seeds = seeds or own.get("seeds", base["seeds"])
    trials = trials or (min(spec.eval.trials, 300) if quick else spec.eval.trials)
    lp = learner or LearnerParams()  # the paper's Algorithm 1 unless a learner is named (reproduce --learner)
    configs, labels, variants = [], [], []
    for v in spec.variants:
        if v.same_as:  # shown from the variant it equals
            continue
        for s in range(seeds):
            configs.append(TrainConfig(scenario, v.team, episodes=episodes, seed=s, reward=v.reward, learner=lp,
                                       preset=f"{name}:{v.label}" + ("" if variant == study_variants.DEFAULT
                                                                     else f"@{variant}")).validate())
            labels.append(f"{v.label}/s{s}")
            variants.append(v.label)
    # The trivial policies run on the same trials once per variant: the yardstick a learned team must beat.
    p = pipeline.make_plan(name, configs, replace(spec.eval, trials=trials), labels=labels, variants=variants,
                           baselines=BASELINES_SHOWN, baselines_once=True)
    return StudyPlan(p.name, p.groups, p.baselines, p.order, quick=quick, spec=spec, episodes=episodes,
                     seeds=seeds, trials=trials, variant=variant, scenario=scenario)


ProgressFn = pipeline.ProgressFn  # (episodes done, total)


def run(p: StudyPlan, on_progress: ProgressFn | None = None,
        should_stop: Callable[[], bool] | None = None) -> dict[str, dict]:
    """Train every group stacked, then evaluate all its runs in one batched call (core.experiments.pipeline.run)."""

    def check_stop() -> None:
        if should_stop and should_stop():
            raise InterruptedError("study stopped")

    return pipeline.run(p, on_progress, pipeline.Hooks(check_stop=check_stop))


def _scores(stats: dict[str, dict], key: str = "mean") -> dict:
    return {k: {"mean": v[key], "ci95": v["ci95" if key == "mean" else "failure_ci95"]} for k, v in stats.items()}


def summarize(name: str, p: StudyPlan, results: dict[str, dict]) -> dict:
    spec = p.spec
    scenario = p.scenario or spec.scenario
    by_variant = p.by_variant()
    stats = {v: variant_stats([results[lab]["trials"] for lab in labs]) for v, labs in by_variant.items()}
    curves = {v: [results[lab]["curve"] for lab in labs] for v, labs in by_variant.items()}
    all_scores = np.concatenate([results[lab]["trials"].score for labs in by_variant.values() for lab in labs])
    lo, hi = float(all_scores.min()), float(all_scores.max()) + 1e-9
    variants = []
    for v in spec.variants:
        if v.same_as:
            src = next(x for x in variants if x["label"] == v.same_as)
            variants.append({**src, "label": v.label, "x": v.x, "team": _team_brief(v.team), "same_as": v.same_as,
                             "note": f"the same team as {v.same_as}: trained once, shown at both x"})
            continue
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
        "scenario": scenario.name, "horizon": scenario.horizon, "variant": p.variant, "variants": variants,
        "reference": reference_of(p),
    }
    claims = [c.evaluate(stats, curves) for c in spec.claims]
    for c, subsets in zip(claims, leave_one_seed_out(spec.claims, by_variant, results), strict=True):
        c.update(subsets)  # the verdict with each seed left out, and whether it holds under all of them
    return {"studies": {name: study}, "claims": claims}


def reference_of(p: StudyPlan) -> dict:
    """Can the question be asked: the centralised full-information policy on the study's scenario and
    protocol (memoised: reproduce computes it beside the training, the summary reads it)."""
    scenario = p.scenario or p.spec.scenario
    return study_reference(scenario, {v.label: v.team for v in p.spec.variants}, p.groups[0].eval)


def _team_brief(t: TeamSpec) -> list[dict]:
    return [{"fire": a.fire, "rescue": a.rescue, "sensing": a.sensing, "comm": a.comm, "theta": a.theta,
             "b_th": a.b_th, "u": a.u, "w": a.w} for a in t.agents]


def run_study(name: str, quick: bool = True, on_progress: ProgressFn | None = None, **plan_kw) -> dict:
    p = plan(name, quick, **plan_kw)
    return summarize(name, p, run(p, on_progress))
