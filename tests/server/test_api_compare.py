"""GET /api/compare's server-side statistics on constructed runs: groups of seeds, across-seed curves,
pooled t- and Wilson intervals, the CSV tables, and the id-list parameter (superscript digits)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from server_helpers import num, parse_csv

from core.spec.presets import PRESETS
from core.spec.specs import to_dict

T975 = {2: 4.302652730, 3: 3.182446305}  # t_{0.975, df}
Z = 1.959963984540054


def config(seed: int, houses: int = 3) -> dict:
    p = PRESETS["fig4-nh1"]
    return {"scenario": {**to_dict(p.scenario), "houses": houses}, "team": to_dict(p.team), "episodes": 6,
            "seed": seed, "reward": "belief", "learner": {}, "preset": "fig4-nh1"}


def make_runs(storage, designs: list[tuple[dict, str, list[float], list[dict] | None, float]],
              summaries: list[dict] | None = None) -> list[int]:
    """Each design: (config, label, system scores per episode, team trials or None, score_last20);
    `summaries`: each evaluated design's evaluation summary (default a bare one)."""
    job = storage.create_job("train", {}, runs_new=[
        {"label": label, "preset": "fig4-nh1", "tags": [], "config": cfg, "seed": cfg["seed"], "code_version": "v",
         "episodes_total": len(curve)} for cfg, label, curve, _, _ in designs])
    held = storage.claim_job("w", 1)
    ids = job["run_ids"]
    storage.start_runs(job["id"], held["attempts"], dict.fromkeys(ids, 0), dict.fromkeys(ids, "d"))
    curves = {rid: [{"episode": e, "system_score": s, "belief_reward": 2 * s, "agent_belief_rewards": [s],
                     "epsilon": 0.1} for e, s in enumerate(d[2])] for rid, d in zip(ids, designs, strict=True)}
    storage.record_progress(job["id"], held["attempts"], curves_new=curves)
    for i, (rid, (_, _, _, trials, last20)) in enumerate(zip(ids, designs, strict=True)):
        if trials is not None:
            summary = summaries[i] if summaries else {"team": {"mean": 0.0}, "baselines": {}}
            storage.save_evaluation(job["id"], held["attempts"], rid, protocol={"trials": len(trials)},
                                    summary=summary, trials={"team": trials},
                                    code_version="v", run_summary={})
        storage.finish_runs(job["id"], held["attempts"], {rid: {"score_last20": last20}})
    storage.finish_job(job["id"], held["attempts"], "succeeded")
    return ids


def trials(scores, steps, failed):
    return [{"trial": i, "score": s, "completion_step": c, "failed": f}
            for i, (s, c, f) in enumerate(zip(scores, steps, failed, strict=True))]


@pytest.fixture
def runs(storage):
    # Design A: three seeds, curves of different lengths; design B: one run without an evaluation.
    return make_runs(storage, [
        (config(0), "a/s0", [1.0, 2.0, 3.0, 4.0], trials([1.0, 2.0], [3, None], [False, True]), 2.5),
        (config(1), "a/s1", [2.0, 4.0, 6.0], trials([4.0, 5.0, 9.0], [4, 6, None], [False, False, True]), 4.0),
        (config(2), "a/s2", [0.0, 0.0, 0.0, 0.0, 5.0], trials([0.5], [2], [False]), 1.0),
        (config(0, houses=4), "b", [7.0, 8.0], None, 7.5),
    ])


def rolling_ref(x, w):
    out = []
    for i in range(len(x)):
        win = x[max(0, i - w + 1): i + 1]
        m = sum(win) / len(win)
        out.append((m, math.sqrt(sum((v - m) ** 2 for v in win) / len(win))))
    return out


def test_groups_of_seeds_and_their_curves(client, runs):
    a0, a1, a2, b = runs
    cmp = client.get("/api/compare", params={"runs": f"{a0},{a1},{a2},{b}", "window": 2}).json()
    assert cmp["grouped"] is True and cmp["episode"] == [0, 1, 2, 3, 4]
    ga, gb = cmp["groups"]
    assert ga["run_ids"] == [a0, a1, a2] and ga["seeds"] == [0, 1, 2] and ga["label"] == "a (3 seeds)"
    assert gb["run_ids"] == [b] and gb["label"] == f"#{b} b" and gb["band"] == "rolling_std"
    assert ga["band"] == "across_seeds" and ga["key"] != gb["key"]
    curves = {0: [1.0, 2.0, 3.0, 4.0], 1: [2.0, 4.0, 6.0], 2: [0.0, 0.0, 0.0, 0.0, 5.0]}
    smooth = {k: [m for m, _ in rolling_ref(v, 2)] for k, v in curves.items()}
    for metric, scale in (("system_score", 1.0), ("belief_reward", 2.0)):
        c = ga["curves"][metric]
        for e in range(5):
            col = [scale * smooth[k][e] for k in curves if e < len(curves[k])]
            raw = [scale * curves[k][e] for k in curves if e < len(curves[k])]
            m = sum(col) / len(col)
            sd = math.sqrt(sum((v - m) ** 2 for v in col) / (len(col) - 1)) if len(col) > 1 else 0.0
            assert c["n"][e] == len(col)
            assert c["mean"][e] == pytest.approx(m) and c["std"][e] == pytest.approx(sd)
            assert c["raw_mean"][e] == pytest.approx(sum(raw) / len(raw))
        one = gb["curves"][metric]
        ref = rolling_ref([scale * 7.0, scale * 8.0], 2)
        assert one["mean"][:2] == pytest.approx([m for m, _ in ref]) and one["std"][:2] == pytest.approx(
            [s for _, s in ref])
        assert one["mean"][2:] == [None, None, None] and one["n"] == [1, 1, 0, 0, 0]


def test_group_summary_pools_trials_with_t_and_wilson_intervals(client, runs):
    a0, a1, a2, b = runs
    ga, gb = client.get("/api/compare", params={"runs": f"{a0},{a1},{a2},{b}"}).json()["groups"]
    s = ga["summary"]
    scores = [1.0, 2.0, 4.0, 5.0, 9.0, 0.5]
    n, m = len(scores), sum(scores) / len(scores)
    sd = math.sqrt(sum((v - m) ** 2 for v in scores) / (n - 1))
    assert s["trials"] == 6 and s["evaluated_runs"] == [a0, a1, a2]
    assert s["score"]["mean"] == pytest.approx(m) and s["score"]["std"] == pytest.approx(sd)
    half = 2.570581836 * sd / math.sqrt(n)  # t_{0.975, 5}
    assert s["score"]["ci95"] == pytest.approx([m - half, m + half], rel=1e-7)
    k, p = 2, 2 / 6  # two failures in six trials: Wilson
    d = 1 + Z * Z / n
    c = (p + Z * Z / (2 * n)) / d
    w = Z * math.sqrt(p * (1 - p) / n + Z * Z / (4 * n * n)) / d
    assert s["failure"]["rate"] == pytest.approx(k / n) and s["failure"]["ci95"] == pytest.approx([c - w, c + w])
    steps = [3, 4, 6, 2]
    ms = sum(steps) / 4
    ss = math.sqrt(sum((v - ms) ** 2 for v in steps) / 3)
    assert s["completion_step"]["mean"] == pytest.approx(ms)
    assert s["completion_step"]["ci95"] == pytest.approx([ms - T975[3] * ss / 2, ms + T975[3] * ss / 2])
    assert s["completed"] == pytest.approx(4 / 6)
    seed_means = [1.5, 6.0, 0.5]
    assert s["seed_score"]["mean"] == pytest.approx(np.mean(seed_means)) and s["seed_score"]["n"] == 3
    assert s["training_score_last20"] == pytest.approx((2.5 + 4.0 + 1.0) / 3)
    none = gb["summary"]
    assert none["trials"] == 0 and none["score"] == {"mean": None, "std": None, "ci95": None, "n": 0}
    assert none["failure"] == {"rate": None, "ci95": None, "n": 0} and none["training_score_last20"] == 7.5


def test_ungrouped_gives_one_group_per_run(client, runs):
    cmp = client.get("/api/compare", params={"runs": ",".join(map(str, runs)), "group": "false"}).json()
    assert [g["run_ids"] for g in cmp["groups"]] == [[r] for r in runs]
    assert all(g["band"] == "rolling_std" for g in cmp["groups"])
    one = cmp["groups"][2]["summary"]  # a single trial: no interval exists
    assert one["trials"] == 1 and one["score"]["ci95"] is None and one["failure"]["ci95"] is not None


def test_csv_tables_carry_the_group_statistics(client, runs):
    ids = ",".join(map(str, runs))
    cmp = client.get("/api/compare", params={"runs": ids, "window": 3}).json()
    rows = parse_csv(client.get("/api/compare.csv", params={"runs": ids, "window": 3}).text)
    assert len(rows) == 5
    for i, row in enumerate(rows):
        for j, g in enumerate(cmp["groups"]):
            c = g["curves"]["system_score"]
            got = row[f"group{j + 1}_system_score_mean3"]
            assert (got == "" and c["mean"][i] is None) or num(got) == pytest.approx(c["mean"][i])
            assert num(row[f"group{j + 1}_system_score_n"]) == c["n"][i]
    r = client.get("/api/compare.csv", params={"runs": ids, "table": "summary"})
    assert r.status_code == 200 and "-summary.csv" in r.headers["content-disposition"]
    summary = parse_csv(r.text)
    assert [row["group"] for row in summary] == [g["label"] for g in cmp["groups"]]
    s = cmp["groups"][0]["summary"]
    assert num(summary[0]["failure_ci95_high"]) == pytest.approx(s["failure"]["ci95"][1])
    assert summary[1]["mean_score"] == ""


def test_summary_csv_carries_each_seeds_potential_and_planner(client, storage):
    """The summary table's potential and planner columns: one value per evaluated run, in run order, as the
    page shows them (a seed's fraction is its own, never pooled); empty where an evaluation has none."""
    def summary(frac, pfrac, opt, plan):
        return {"team": {"mean": 1.0, "potential_fraction": frac, "planner_fraction": pfrac},
                "baselines": {"optimum": {"mean": opt}, "planner": {"mean": plan}}}
    t = trials([1.0], [2], [False])
    ids = make_runs(storage, [(config(0), "a/s0", [1.0], t, 1.0), (config(1), "a/s1", [1.0], t, 1.0),
                              (config(0, houses=4), "b", [1.0], t, 1.0)],
                    summaries=[summary(0.25, 0.5, 10.0, 9.0), summary(0.75, 1.25, 10.5, 9.5),
                               {"team": {"mean": 1.0}, "baselines": {}}])
    rows = parse_csv(client.get("/api/compare.csv", params={"runs": ",".join(map(str, ids)),
                                                             "table": "summary"}).text)
    a, b = rows
    assert (a["potential_fractions"], a["planner_fractions"]) == ("0.25 0.75", "0.5 1.25")
    assert (a["optimum_means"], a["planner_means"]) == ("10 10.5", "9 9.5")
    assert b["potential_fractions"] == b["planner_fractions"] == b["optimum_means"] == b["planner_means"] == ""


@pytest.mark.parametrize("bad", ["¹", "1,²", "١", "①", "1e3", "0", "1000000000001", "-1", "1;2", " , "])
def test_id_lists_refuse_what_int_cannot_read(client, runs, bad):
    for path in ("/api/compare", "/api/compare.csv"):
        r = client.get(path, params={"runs": bad})
        assert r.status_code == 422, (path, bad, r.text)
        assert r.json()["field"] == "runs" and r.json()["detail"].startswith("runs: ")


def test_id_lists_accept_what_the_pattern_allows(client, runs):
    a = runs[0]
    for ok in (f"{a}", f" {a} , {a}", f"{a},,{a},", f"00{a}"):
        r = client.get("/api/compare", params={"runs": ok})
        assert r.status_code == 200, (ok, r.text)
        assert r.json()["groups"][0]["run_ids"] == [a]


def test_parse_ids_reads_ascii_digits_only():
    """The guard behind the pattern: `str.isdigit` takes '¹' and `int` does not (that was a 500)."""
    from server.api.errors import ApiError
    from server.api.routes.compare import parse_ids

    assert parse_ids(" 3, 1,3,,") == [3, 1]
    for bad in ("¹", "1,²", "١٢", "0", "1000000000001"):
        with pytest.raises(ApiError) as e:
            parse_ids(bad)
        assert e.value.status == 422 and e.value.field == "runs"
