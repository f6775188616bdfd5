"""`htlab reproduce` keeps each finished run in OUT/runs, so a cut-off run resumes: the same command trains only
what is missing and writes the numbers an uncut run writes; a key of everything a run depends on keeps a
changed command, a new commit or an unreadable file from being trusted."""

from __future__ import annotations

import json

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from server_helpers import same_results

from core.experiments import pipeline
from core.learning.config import LearnerParams
from core.studies import catalog as studies
from server.cli import main
from server.cli import reproduce as reproduce_cmd
from server.cli.kept_runs import DIR, KeptRuns

LP = LearnerParams(hidden=(16,), learning_starts=32, batch_size=16, buffer_size=2000)


@pytest.fixture(scope="module")
def whole():
    plan = studies.plan("fig4a", True, episodes=16, seeds=2, trials=20, learner=LP)
    return plan, pipeline.run(plan)


@settings(max_examples=12, deadline=None)
@given(st.data())
def test_the_rest_of_a_plan_gives_the_numbers_of_the_whole(whole, tmp_path_factory, data):
    plan, ref = whole
    labels = [lab for g in plan.groups for lab in g.labels]
    done = data.draw(st.lists(st.sampled_from(labels), unique=True))
    store = KeptRuns(tmp_path_factory.mktemp("out"), "v1")
    store.split(plan)
    store.keep(plan.name, {lab: ref[lab] for lab in done})
    kept, rest = store.split(plan)
    assert set(kept) == set(done)
    if rest is None:
        assert set(done) == set(labels)
        return
    assert {lab for g in rest.groups for lab in g.labels} == set(labels) - set(done)
    assert rest.total_episodes == plan.total_episodes - sum(16 for _ in done)
    got = {**kept, **pipeline.run(rest)}
    same_results({lab: got[lab] for lab in labels}, ref)  # runs are stacking-invariant


def test_a_kept_run_is_not_trusted_under_another_key(whole, tmp_path):
    plan, ref = whole
    store = KeptRuns(tmp_path, "v1")
    store.split(plan)
    store.keep(plan.name, ref)
    assert store.split(plan)[1] is None  # every run kept
    assert KeptRuns(tmp_path, "v2").split(plan)[0] == {}  # another commit trains again
    longer = studies.plan("fig4a", True, episodes=24, seeds=2, trials=20, learner=LP)
    assert KeptRuns(tmp_path, "v1").split(longer)[0] == {}  # another command too
    files = sorted((tmp_path / DIR).glob("*.pkl"))
    assert len(files) == len(ref)
    files[0].write_bytes(b"cut off mid-wr")  # an unreadable file is trained again
    kept, rest = KeptRuns(tmp_path, "v1").split(plan)
    assert len(kept) == len(ref) - 1 and sum(len(g) for g in rest.groups) == 1


def _numbers(out) -> dict:
    r = json.loads((out / "results.json").read_text())
    return {"claims": r["claims"], "studies": r["studies"]}


@pytest.mark.slow
def test_a_cut_off_reproduce_resumes_where_it_stopped(tmp_path, monkeypatch, capsys):
    cmd = ["reproduce", "--quick", "--only", "fig4a,fig7", "--episodes", "8", "--seeds", "2", "--trials", "16",
           "--workers", "1"]
    assert main([*cmd, "--out", str(tmp_path / "uncut")]) == 0
    assert "resuming" not in capsys.readouterr().err
    real, calls = studies.run, []

    def cut_off(plan, progress=None):  # Ctrl-C while the second study trains
        calls.append(plan.name)
        if len(calls) == 2:
            raise KeyboardInterrupt
        return real(plan, progress)

    monkeypatch.setattr(reproduce_cmd.studies, "run", cut_off)
    assert main([*cmd, "--out", str(tmp_path / "cut")]) == 130
    assert not (tmp_path / "cut" / "results.json").exists()
    assert "6 finished runs are kept in" in capsys.readouterr().err
    monkeypatch.setattr(reproduce_cmd.studies, "run", lambda plan, progress=None: calls.append(plan.name) or
                        real(plan, progress))
    assert main([*cmd, "--out", str(tmp_path / "cut")]) == 0
    assert calls == ["fig4a", "fig7", "fig7"]  # the second try trains only the study that was cut off
    err = capsys.readouterr().err
    assert "resuming: 6 of 14 runs were kept" in err, err
    assert _numbers(tmp_path / "cut") == _numbers(tmp_path / "uncut")
    assert json.loads((tmp_path / "cut" / "results.json").read_text())["meta"]["kept_runs"] == 6
