"""storage.runs listing at scale: a few hundred runs with varied configs, every filter and sort of the SQL
query against a plain Python filter of all runs, pages that tile the whole list, facets that count it."""

from __future__ import annotations

import itertools
import random

import pytest

from core.experiments.configs import build_config
from storage import Storage

PRESETS = ("fig4-nh0", "fig4-nh1", "fig4-nh2", "firefighting-classic")
TAGS = ("a", "b", "c_1", "x%")
STATUSES = ("queued", "running", "succeeded", "failed", "cancelled")
LABELS = ("alpha", "Beta run", "gamma_1", "delta 50%", "")


def team_key(config: dict) -> str:
    """The key as the docs define it: f<fire>r<rescue>s<sensing>c<comm>[t<theta>] per agent, joined by '-'."""
    return "-".join(f"f{a['fire']}r{a['rescue']}s{a['sensing']}c{a['comm']}"
                    + ("" if a["theta"] is None else f"t{float(a['theta'])!r}") for a in config["team"]["agents"])


def scenario_name(config: dict) -> str:
    return config["scenario"].get("name") or "custom"


def scenario_key(config: dict) -> str:
    s = config["scenario"]
    return f"{scenario_name(config)}:{s['houses']}h:T{s['horizon']}"


@pytest.fixture(scope="module")
def db(tmp_path_factory):
    """300 runs: presets x horizons x thetas x seeds, random labels, tags and statuses (seeded)."""
    rng = random.Random(7)
    base = {p: build_config(p, None).to_dict() for p in PRESETS}
    rows = []
    for i in range(300):
        cfg = {**base[PRESETS[i % 4]]}
        cfg["scenario"] = {**cfg["scenario"], "horizon": rng.choice([10, 30]),
                           "name": rng.choice([cfg["scenario"]["name"], ""])}
        agents = [dict(a) for a in cfg["team"]["agents"]]
        if rng.random() < 0.3:
            agents[0]["theta"] = rng.choice([0.5, 2.0])
        cfg["team"] = {**cfg["team"], "agents": agents}
        seed = rng.randrange(5)
        rows.append({"label": rng.choice(LABELS) + ("" if rng.random() < 0.5 else f" {i}"), "preset": cfg["preset"],
                     "tags": rng.sample(TAGS, rng.randrange(3)), "config": cfg, "seed": seed, "code_version": "v",
                     "episodes_total": 10})
    st = Storage(tmp_path_factory.mktemp("runs") / "h.sqlite")
    ids = st.create_job("train", {}, runs_new=rows)["run_ids"]
    with st.db.write() as c:  # statuses, progress and scores as jobs leave them (cheaply, straight in SQL)
        from storage import runs

        for rid in ids:
            s = rng.choice(STATUSES)
            summary = {"mean_score": round(rng.uniform(-1, 3), 3), "failure_rate": rng.random()} \
                if s == "succeeded" and rng.random() < 0.7 else {}
            runs.update(c, rid, 1.0, status=s, summary=summary, episodes_done=rng.randrange(11))
    yield st, {rid: {**r, "id": rid} for rid, r in zip(ids, rows, strict=True)}
    st.close()


def reference(all_runs: dict, stored: dict, *, status=None, preset=None, tag=None, team=None, scenario=None,
              q=None, job_id=None) -> list[int]:
    """The runs a filter selects, by plain Python over every run (`stored`: the rows as stored, by id)."""
    out = []
    for rid, r in all_runs.items():
        s = stored[rid]
        if status and s["status"] not in status:
            continue
        if preset and r["preset"] != preset:
            continue
        if tag and tag not in r["tags"]:
            continue
        if team and team_key(r["config"]) != team:
            continue
        if scenario and scenario not in (scenario_key(r["config"]), scenario_name(r["config"])):
            continue
        if job_id is not None and s["job_id"] != job_id:
            continue
        words = (q or "").lower().split()
        if not all(w in r["label"].lower() or w in r["preset"].lower() or w.removeprefix("#") == str(rid)
                   for w in words):
            continue
        out.append(rid)
    return out


def ordered(ids: list[int], key, desc: bool) -> list[int]:
    """SQL's ORDER BY key IS NULL, key, id (both in the direction asked)."""
    have = sorted((i for i in ids if key(i) is not None), key=lambda i: (key(i), i), reverse=desc)
    return have + sorted((i for i in ids if key(i) is None), reverse=desc)


def test_every_filter_matches_a_python_filter_of_all_runs(db):
    st, all_runs = db
    any_run = next(iter(all_runs.values()))
    cases = [{}, {"status": ["succeeded"]}, {"status": ["queued", "failed"]}, {"preset": "fig4-nh1"},
             {"tag": "a"}, {"tag": "x%"}, {"tag": "nope"}, {"team": team_key(any_run["config"])},
             {"team": "f9r9s9c9"}, {"scenario": "disaster-relief"}, {"scenario": "custom"},
             {"scenario": "disaster-relief:3h:T10"}, {"scenario": "firefighting-classic:3h:T30"},
             {"q": "beta"}, {"q": "BETA RUN"}, {"q": "50%"}, {"q": "%"}, {"q": "_1"}, {"q": "nh2"},
             {"q": "a 1"}, {"q": "#7"}, {"q": "123"}, {"q": "#12 1"}, {"q": "#"}, {"q": "#x1"},
             {"job_id": 1}, {"job_id": 2},
             {"preset": "fig4-nh2", "tag": "b", "status": ["succeeded", "running"]},
             {"scenario": "disaster-relief", "team": team_key(any_run["config"]), "q": "a"}]
    teams = {team_key(r["config"]) for r in all_runs.values()}
    assert len(teams) >= 8  # the thetas made several teams of one preset
    cases += [{"team": t} for t in sorted(teams)]
    nonempty = 0
    stored = {r["id"]: r for r in st.list_runs(limit=10_000)[0]}
    for f in cases:
        want = sorted(reference(all_runs, stored, **f))
        got, total = st.list_runs(sort="id", limit=1000, brief=True, **f)
        assert [r["id"] for r in got] == want, f
        assert total == len(want), f
        ids, count = st.run_ids(limit=10_000, **f)  # "select every match": the same runs, newest first
        assert ids == want[::-1] and count == total, f
        if len(want) > 3:
            assert st.run_ids(limit=3, **f) == (want[::-1][:3], total), f
        nonempty += bool(want)
    # the cases select something (the impossible ones aside: tag nope, team f9r9s9c9, job 2, q "#", q "#x1")
    assert nonempty >= len(cases) - 5


def test_the_brief_is_the_config_in_short(db):
    st, all_runs = db
    for r in st.list_runs(limit=1000, brief=True)[0]:
        cfg = all_runs[r["id"]]["config"]
        b = r["brief"]
        assert "config" not in r and b["team"]["key"] == team_key(cfg)
        assert b["team"]["agents"] == [{k: a[k] for k in ("fire", "rescue", "sensing", "comm", "theta")}
                                       for a in cfg["team"]["agents"]]
        assert b["scenario"]["key"] == scenario_key(cfg) and b["scenario"]["horizon"] == cfg["scenario"]["horizon"]
        assert b["scenario"]["channel"] == cfg["scenario"]["comm"]["channel"]
        assert (b["reward"], b["episodes"]) == (cfg["reward"], cfg["episodes"])


@pytest.mark.parametrize("sort", ["id", "-id", "seed", "-seed", "score", "-score", "team", "-team", "label",
                                  "-scenario", "episodes"])
def test_sorted_pages_tile_the_filtered_list(db, sort):
    st, all_runs = db
    stored = {r["id"]: r for r in st.list_runs(limit=10_000)[0]}
    keys = {"id": lambda i: i, "seed": lambda i: all_runs[i]["seed"],
            "score": lambda i: stored[i]["summary"].get("mean_score"),
            "team": lambda i: team_key(all_runs[i]["config"]), "label": lambda i: all_runs[i]["label"],
            "scenario": lambda i: scenario_key(all_runs[i]["config"]), "episodes": lambda i: stored[i]["episodes_done"]}
    for f in ({}, {"status": ["succeeded"]}, {"tag": "b"}):
        want = ordered(reference(all_runs, stored, **f), keys[sort.lstrip("-")], sort.startswith("-"))
        for limit in (7, 50):
            pages = []
            for offset in itertools.count(0, limit):
                page, total = st.list_runs(sort=sort, limit=limit, offset=offset, brief=True, **f)
                assert total == len(want)
                if not page:
                    break
                pages += [r["id"] for r in page]
            assert pages == want, (sort, f, limit)
        singles = [st.list_runs(sort=sort, limit=1, offset=o, **f)[0][0]["id"] for o in range(0, len(want), 17)]
        assert singles == want[::17]
        assert st.list_runs(sort=sort, limit=5, offset=len(want), **f)[0] == []


def test_facets_count_what_the_filters_select(db):
    st, all_runs = db
    f = st.run_facets()
    assert sum(t["count"] for t in f["teams"]) == len(all_runs) == sum(s["count"] for s in f["statuses"])
    for t in f["teams"]:
        assert st.list_runs(team=t["key"])[1] == t["count"]
    for s in f["scenarios"]:
        assert st.list_runs(scenario=s["key"])[1] == s["count"]
        assert s["key"].startswith(s["name"] + ":")
    for tag in f["tags"]:
        assert st.list_runs(tag=tag["key"])[1] == tag["count"]
    assert {t["key"] for t in f["tags"]} == {t for r in all_runs.values() for t in r["tags"]}
    for p in f["presets"]:
        assert st.list_runs(preset=p["key"])[1] == p["count"]


def test_edit_run_sets_tags_and_label_only(tmp_path):
    st = Storage(tmp_path / "h.sqlite")
    cfg = build_config("fig4-nh1", None).to_dict()
    rid = st.create_job("train", {}, runs_new=[{"label": "a", "preset": "fig4-nh1", "tags": ["t"], "config": cfg,
                                                "seed": 0, "code_version": "v", "episodes_total": 10}])["run_ids"][0]
    before = st.get_run(rid)
    after = st.edit_run(rid, tags=["x", "y"])
    assert after["tags"] == ["x", "y"] and after["label"] == "a"
    assert st.edit_run(rid, label="b")["tags"] == ["x", "y"]
    assert st.edit_run(rid)["label"] == "b"  # nothing asked: unchanged
    assert st.edit_run(rid, tags=[])["tags"] == []
    assert {k: v for k, v in st.get_run(rid).items() if k not in ("tags", "label", "updated_at")} == \
        {k: v for k, v in before.items() if k not in ("tags", "label", "updated_at")}
    assert st.edit_run(rid + 1, tags=["x"]) is None
    assert st.list_runs(tag="y")[1] == 0 and st.list_runs(q="b")[1] == 1
    st.close()
