"""core.experiments.sweep: expansion (runs = points x seeds, each config differs from the base only in the
varied field), checks naming the field, and the summary against a plain recomputation from constructed results."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import stats as sps

from core.evaluation.evaluate import OptimumResults, PlannerResults, TrialResults, report
from core.experiments import sweep
from core.spec.specs import SpecError, to_dict

BASE = {"preset": "fig4-nh1", "episodes": 16, "trials": 20}


def spec(*vary, **kw):
    return sweep.parse({**BASE, "vary": list(vary), **kw})


def flat(d, prefix=""):
    """{dotted path: leaf} of a nested dict / list."""
    out = {}
    if isinstance(d, dict):
        for k, v in d.items():
            out.update(flat(v, f"{prefix}.{k}" if prefix else k))
    elif isinstance(d, list):
        for i, v in enumerate(d):
            out.update(flat(v, f"{prefix}[{i}]"))
    else:
        out[prefix] = d
    return out


CASES = [
    ([{"field": "theta", "agents": [0], "values": [0.5, 1, 2, 5]}], 3),
    ([{"field": "b_th", "values": [0.5, 0.9]}], 2),
    ([{"field": "fire", "agents": [1, 2], "values": [1, 3, 5]}], 1),
    ([{"field": "horizon", "values": [10, 20]}, {"field": "comm.channel", "values": ["all", "none", "ring"]}], 2),
    ([{"field": "theta", "agents": [0], "values": [None, 2]}, {"field": "theta", "agents": [2], "values": [1, 5]}], 2),
    ([{"field": "scenario.observation.base_accuracy", "values": [0.3, 0.5]},
      {"field": "episodes", "values": [8, 16]}], 1),
]


@pytest.mark.parametrize("vary,seeds", CASES)
def test_runs_are_points_times_seeds_and_differ_only_in_the_varied_field(vary, seeds):
    s = spec(*vary, seeds=seeds)
    p = sweep.plan(s)
    points = math.prod(len(v["values"]) for v in vary)
    assert s.runs == len(p.items) == points * seeds
    assert len(p.points) == points and len({pt.label for pt in p.points}) == points
    base = flat(to_dict(s.base))
    for it in p.items:
        pt = next(pt for pt in p.points if it.variant == pt.label)
        changed = {k for k, v in flat(to_dict(it.config)).items() if base[k] != v}
        expected = set()
        for v, x in zip(s.vary, pt.values, strict=True):
            if v.is_agent:
                agents = v.agents if v.agents is not None else range(s.base.team.n)
                keys = {f"team.agents[{a}].{v.field}" for a in agents}
            elif v.field == "episodes":
                keys = {"episodes"}
            else:
                keys = {f"scenario.{v.field}"}
            assert all(flat(to_dict(it.config))[k] == x for k in keys)
            expected |= {k for k in keys if base[k] != x}
        seed_changed = {"seed"} if it.config.seed != s.base.seed else set()
        assert changed == expected | seed_changed
    # every point has the same seeds: base.seed .. base.seed + seeds - 1
    for labels in p.by_variant().values():
        assert sorted(next(i.config.seed for i in p.items if i.label == lab) for lab in labels) == list(range(seeds))


def test_points_stack_where_the_learner_allows():
    p = sweep.plan(spec({"field": "theta", "agents": [0], "values": [0.5, 1, 2, 5]}, seeds=3))
    assert len(p.groups) == 1 and len(p.groups[0]) == 12  # team values only: one Trainer
    p = sweep.plan(spec({"field": "horizon", "values": [10, 20]}, seeds=2))
    assert sorted(len(g) for g in p.groups) == [2, 2]  # a different scenario: a Trainer each


def test_round_trip_through_to_dict():
    s = spec({"field": "theta", "agents": "all", "values": [None, 1.5]}, {"field": "horizon", "values": [10, 30]},
             seeds=2, seed=7)
    again = sweep.parse(s.to_dict())
    assert again == s
    assert sweep.plan(again).order == sweep.plan(s).order


@pytest.mark.parametrize("vary,field,words", [
    ({"field": "thet", "values": [1]}, "vary[0].field", "unknown field"),
    ({"field": "theta", "values": []}, "vary[0].values", "1..16"),
    ({"field": "theta", "values": list(range(17))}, "vary[0].values", "1..16"),
    ({"field": "theta", "values": [1, -1]}, "vary[0].values[1]", "theta must be a number in [0.0, 1000000.0]"),
    ({"field": "b_th", "values": [0]}, "vary[0].values[0]", "b_th must be a number in (0.0, 1.0]"),
    ({"field": "fire", "values": [2.5]}, "vary[0].values[0]", "fire must be an integer in 0..5"),
    ({"field": "comm.channel", "values": ["radio"]}, "vary[0].values[0]", "one of all, none, ring"),
    ({"field": "theta", "agents": [3], "values": [1]}, "vary[0].agents[0]", "in 0..2, got 3 (the team has 3 agents)"),
    ({"field": "theta", "agents": [0, 0], "values": [1]}, "vary[0].agents[1]", "twice"),
    ({"field": "horizon", "agents": [0], "values": [10]}, "vary[0].agents", "only agent fields"),
    ({"field": "theta", "values": [1, 1.0]}, "vary[0].values[1]", "twice"),
    ({"field": "auxiliary", "values": [1, 3]}, "vary[0].values[1]", "scenario.auxiliary"),
    ({"field": "theta", "values": [1], "step": 2}, "vary[0].step", "unknown field"),
])
def test_bad_entries_name_their_field(vary, field, words):
    with pytest.raises(SpecError) as e:
        spec(vary)
    assert e.value.field == field and words in e.value.message, str(e.value)
    assert "\n" not in str(e.value)


def test_bad_sweeps_name_their_field():
    th = {"field": "theta", "values": [1, 2]}
    cases = [
        ({"vary": []}, "vary"), ({"vary": [th, th, th]}, "vary"), ({"vary": [th], "seeds": 0}, "seeds"),
        ({"vary": [th], "seeds": 11}, "seeds"), ({"vary": [th], "trials": 0}, "trials"),
        ({"vary": [th], "colour": 1}, "colour"), ({"vary": [th, {"field": "theta", "agents": [1], "values": [3]}]},
                                                   "vary[1].field"),
        ({"vary": [{"field": "theta", "values": list(range(9))}, {"field": "horizon", "values": list(range(1, 9))}]},
         "vary"),  # 72 points
    ]
    for body, field in cases:
        with pytest.raises(SpecError) as e:
            sweep.parse({**BASE, **body})
        assert e.value.field == field, (body, str(e.value))
    with pytest.raises(SpecError) as e:  # a grid whose combination breaks a cross-field rule
        sweep.parse({**BASE, "vary": [{"field": "sudden_event", "values": [None, 20]},
                                      {"field": "horizon", "values": [10, 30]}]})
    assert e.value.field == "vary" and "sudden_event=20, horizon=10" in e.value.message
    with pytest.raises(SpecError) as e:
        sweep.parse({"vary": [th]})
    assert e.value.field == "preset"


# ---------------------------------------------------------------------------------------------- summary
def fake_results(p: sweep.SweepPlan, trials: int = 40, episodes: int = 300) -> dict:
    """Constructed results per run: random trials, a random curve, the random and optimum baselines."""
    rng = np.random.default_rng(3)
    out = {}
    rand = TrialResults(rng.normal(2, 1, trials), rng.integers(-1, 30, trials), rng.random(trials) < 0.6)
    for k, it in enumerate(p.items):
        comp = rng.integers(-1, 30, trials)
        comp[: k % 2] = 5  # at least one completed trial
        learned = TrialResults(rng.normal(k % 5, 2, trials), comp, rng.random(trials) < 0.3,
                               rng.random(trials))
        opt = OptimumResults(rng.normal(9, 1, trials), rng.integers(1, 20, trials), np.zeros(trials, bool),
                             potential={"value": 9.0, "method": "exact", "seconds": 0.1})
        plan = PlannerResults(rng.normal(7, 1, trials), rng.integers(1, 20, trials), np.zeros(trials, bool),
                              planner={"method": "exact", "knows": "its belief", "cpu_seconds": 0.2})
        base = {"random": rand, "optimum": opt, "planner": plan}
        curve = [{"episode": e, "system_score": float(rng.normal(e / 100, 1)), "belief_reward": float(rng.random())}
                 for e in range(episodes)]
        out[it.label] = {"trials": learned, "baselines": base, "report": report(learned, base), "curve": curve}
    return out


def t_ci(x):
    x = np.asarray(x, float)
    m, s, n = x.mean(), x.std(ddof=1), len(x)
    h = sps.t.ppf(0.975, n - 1) * s / math.sqrt(n)
    return m, m - h, m + h


def test_summary_against_a_plain_recomputation():
    s = spec({"field": "theta", "agents": [0], "values": [0.5, 2]}, {"field": "b_th", "values": [0.5, 0.7, 0.9]},
             seeds=3)
    p = sweep.plan(s)
    res = fake_results(p)
    summ = p.summary(res)
    assert summ["shape"] == [2, 3] and len(summ["points"]) == 6 and summ["runs_total"] == 18
    for pt in summ["points"]:
        labels = [it.label for it in p.items if it.variant == pt["label"]]
        assert pt["runs"] == labels and len(labels) == 3
        tr = [res[lab]["trials"] for lab in labels]
        m, lo, hi = t_ci([t.score.mean() for t in tr])
        assert pt["score"]["mean"] == pytest.approx(m) and pt["score"]["ci95"] == pytest.approx([lo, hi])
        m, lo, hi = t_ci([t.failed.mean() for t in tr])
        assert pt["failure_rate"]["mean"] == pytest.approx(m)
        assert pt["failure_rate"]["ci95"] == pytest.approx([max(0, lo), min(1, hi)])
        pooled = np.concatenate([t.failed for t in tr])
        assert pt["failure_pooled"]["rate"] == pytest.approx(pooled.mean())
        m, lo, hi = t_ci([t.completion_step[t.completion_step >= 0].mean() for t in tr])
        assert pt["completion_step"]["mean"] == pytest.approx(m)
        m, lo, hi = t_ci([t.completion_score.mean() for t in tr])
        assert pt["completion_score"]["mean"] == pytest.approx(m)
        fr = [(t.score.mean() - res[lab]["baselines"]["random"].score.mean())
              / (res[lab]["baselines"]["optimum"].score.mean() - res[lab]["baselines"]["random"].score.mean())
              for lab, t in zip(labels, tr, strict=True)]
        assert pt["potential_fraction"]["mean"] == pytest.approx(np.mean(fr))
        assert pt["baselines"]["optimum"]["mean"] == pytest.approx(res[labels[0]]["baselines"]["optimum"].score.mean())
        assert pt["potential"] == {"value": 9.0, "method": "exact", "knows": "knows the state"}  # no timing
        fr = [(t.score.mean() - res[lab]["baselines"]["random"].score.mean())
              / (res[lab]["baselines"]["planner"].score.mean() - res[lab]["baselines"]["random"].score.mean())
              for lab, t in zip(labels, tr, strict=True)]
        assert pt["planner_fraction"]["mean"] == pytest.approx(np.mean(fr))
        assert pt["planner"] == {"method": "exact", "knows": "its belief"}
        # the curve band: each seed's trailing 20-episode mean, then mean and sample std across seeds
        band = pt["curve"]["system_score"]
        assert len(band["episode"]) <= sweep.CURVE_POINTS and band["episode"][0] == 0 and band["episode"][-1] == 299
        for j, e in enumerate(band["episode"]):
            per_seed = [np.mean([r["system_score"] for r in res[lab]["curve"][max(0, e - 19):e + 1]]) for lab in labels]
            assert band["mean"][j] == pytest.approx(np.mean(per_seed))
            assert band["std"][j] == pytest.approx(np.std(per_seed, ddof=1))
            assert band["n"][j] == 3
    # the grid: z[metric][j][i] is the point with the first field's i-th and the second's j-th value
    g = summ["grid"]
    assert g["x"] == ["0.5", "2"] and g["y"] == ["0.5", "0.7", "0.9"]
    for pt in summ["points"]:
        i, j = pt["index"]
        assert g["z"]["score"][j][i] == pt["score"]["mean"]
        assert g["z"]["failure_rate"][j][i] == pt["failure_rate"]["mean"]


def test_one_seed_has_no_interval_and_the_summary_is_strict_json():
    import json

    p = sweep.plan(spec({"field": "theta", "values": [1, 2]}, seeds=1))
    summ = p.summary(fake_results(p, episodes=10))
    json.dumps(summ, allow_nan=False)
    assert all(pt["score"]["ci95"] is None and pt["score"]["n"] == 1 for pt in summ["points"])
    assert summ["grid"] is None


def test_chart_rows_hold_what_the_charts_draw():
    p = sweep.plan(spec({"field": "theta", "agents": [0], "values": [None, 1, 5]}, seeds=2))
    summ = p.summary(fake_results(p, episodes=200))
    cols, rows = sweep.chart_rows(summ, "score")
    assert [r["point"] for r in rows] == [pt["label"] for pt in summ["points"]]
    assert [r["theta[0]"] for r in rows] == ["rational", 1, 5]
    assert {"score_mean", "score_ci95_low", "score_ci95_high", "optimum_mean", "random_mean"} <= set(cols)
    assert [r["score_mean"] for r in rows] == [pt["score"]["mean"] for pt in summ["points"]]
    _, rows = sweep.chart_rows(summ, "curves")
    assert len(rows) == sum(len(pt["curve"]["system_score"]["episode"]) for pt in summ["points"])
    _, rows = sweep.chart_rows(summ, "failure")
    assert [r["failure_rate_mean"] for r in rows] == [pt["failure_rate"]["mean"] for pt in summ["points"]]
    with pytest.raises(ValueError):
        sweep.chart_rows(summ, "pie")
