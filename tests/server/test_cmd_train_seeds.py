"""`htlab train --seeds N`: N seeds stacked in one Trainer through core.experiments.pipeline, each a run directory that
trains, resumes and evaluates like a single run; with --trials, the evaluation table; on worker processes
(--workers), the files of one process."""

from __future__ import annotations

import json

from core.experiments import pipeline
from server.cli import main

TINY = ["--preset", "fig4-nh1", "--episodes", "16", "--horizon", "10"]


def test_seeds_are_stacked_in_one_trainer_and_train_as_each_alone(tmp_path, monkeypatch):
    made = []
    real = pipeline.make_trainer

    def spy(configs):
        made.append([c.seed for c in configs])
        return real(configs)

    monkeypatch.setattr(pipeline, "make_trainer", spy)
    out = tmp_path / "seeds"
    assert main(["train", *TINY, "--seed", "3", "--seeds", "2", "--workers", "1", "--out", str(out)]) == 0
    assert made == [[3, 4]]  # one Trainer, both seeds
    assert sorted(p.name for p in out.iterdir()) == ["seed3", "seed4"]
    for s in (3, 4):
        assert json.loads((out / f"seed{s}" / "config.json").read_text())["config"]["seed"] == s
    assert main(["train", *TINY, "--seed", "4", "--out", str(tmp_path / "alone")]) == 0
    # stacking changes nothing about a run: seed 4 beside seed 3 learns exactly what it learns alone
    assert (out / "seed4" / "curve.csv").read_text() == (tmp_path / "alone" / "curve.csv").read_text()
    assert (out / "seed3" / "curve.csv").read_text() != (out / "seed4" / "curve.csv").read_text()


def test_seeds_with_trials_print_the_evaluation_table_of_what_evaluate_finds(tmp_path, capsys):
    out = tmp_path / "seeds"
    assert main(["train", *TINY, "--seeds", "2", "--trials", "30", "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    lines = {ln.split("  ")[0].strip(): ln for ln in printed.splitlines()}
    for name in ("team seed0", "team seed1", "team, 2 seeds pooled", "random", "stay", "worst", "optimum"):
        assert name in lines, (name, printed)
    assert "policy" in printed and "95% CI" in printed and "of potential" in printed
    assert any(ln.startswith("optimum: exact") for ln in printed.splitlines())
    pooled = json.loads((out / "summary.json").read_text())
    assert pooled["trials"] == 60 and pooled["seeds"] == 2
    for s in (0, 1):
        saved = json.loads((out / f"seed{s}" / "evaluation.json").read_text())
        assert saved["team"]["trials"] == 30 and set(saved["baselines"]) >= {"random", "stay", "worst", "optimum"}
        t = saved["team"]
        cells = lines[f"team seed{s}"].split()
        assert cells[2:5] == [f"{t['mean']:.3f}", f"{t['std']:.3f}", f"[{t['ci95'][0]:.3f},"]
        assert cells[6] == f"{t['failure_rate']:.1%}"
        # `htlab evaluate` on the saved run, with the same protocol, finds the same numbers
        assert main(["evaluate", str(out / f"seed{s}"), "--trials", "30", "--json"]) == 0
        again = json.loads(capsys.readouterr().out)
        assert again["team"] == t and again["baselines"]["stay"] == saved["baselines"]["stay"]
    # the pooled row: both seeds' trials together
    means = [json.loads((out / f"seed{s}" / "evaluation.json").read_text())["team"]["mean"] for s in (0, 1)]
    assert abs(pooled["mean"] - sum(means) / 2) < 1e-12


def test_seeds_resume_and_refuse_bad_input(tmp_path, capsys):
    out = tmp_path / "seeds"
    assert main(["train", *TINY[:2], "--episodes", "8", "--horizon", "10", "--seeds", "2", "--out", str(out)]) == 0
    assert main(["train", *TINY, "--seeds", "2", "--out", str(out)]) == 2
    assert "already holds a run" in capsys.readouterr().err
    assert main(["train", "--resume", "--episodes", "16", "--out", str(out)]) == 0
    for s in (0, 1):
        assert len((out / f"seed{s}" / "curve.csv").read_text().splitlines()) == 1 + 16
        assert json.loads((out / f"seed{s}" / "config.json").read_text())["episodes_done"] == 16
    for bad, text in [(["--seeds", "0"], "--seeds: must be an integer in 1..64, got 0"),
                      (["--seeds", "65"], "--seeds: must be an integer in 1..64"),
                      (["--trials", "-1"], "--trials: must be 0")]:
        assert main(["train", *TINY, *bad, "--out", str(tmp_path / "bad")]) == 2
        assert text in capsys.readouterr().err
    assert not (tmp_path / "bad").exists()


def test_seeds_on_worker_processes_write_what_one_process_writes(tmp_path):
    one, two = tmp_path / "one", tmp_path / "two"
    seeds = [*TINY[:2], "--episodes", "8", "--horizon", "10", "--seeds", "3", "--trials", "20"]
    assert main(["train", *seeds, "--workers", "1", "--out", str(one)]) == 0
    assert main(["train", *seeds, "--workers", "2", "--out", str(two)]) == 0  # stacks of 2 and 1 seeds
    for more in ("1", "2"):  # and resumed on each
        assert main(["train", "--resume", "--episodes", "16", "--workers", more, "--out", str(one if more == "1"
                                                                                              else two)]) == 0

    def steady(path):  # an evaluation less how long its potential and its planner took
        doc = json.loads(path.read_text())
        doc["planner"] = {k: v for k, v in doc["planner"].items() if k not in ("seconds", "cpu_seconds")}
        return {k: v for k, v in doc.items() if k not in ("potential", "code_version")}

    for s in range(3):
        a, b = one / f"seed{s}", two / f"seed{s}"
        assert (a / "curve.csv").read_text() == (b / "curve.csv").read_text() and \
            len((a / "curve.csv").read_text().splitlines()) == 1 + 16
        assert json.loads((a / "config.json").read_text()) == json.loads((b / "config.json").read_text())
        assert (a / "evaluation.csv").read_text() == (b / "evaluation.csv").read_text()
        assert steady(a / "evaluation.json") == steady(b / "evaluation.json")
