"""`htlab train` / `htlab evaluate` / `htlab reproduce` as a user runs them."""

import csv
import json
import subprocess
import sys

import pytest

from core.evaluation.evaluate import ALL_BASELINES
from server import csvout
from server.cli import main
from server.cli import train as cmd_train


def read_csv(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def test_train_then_evaluate(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["train", "--preset", "fig4-nh1", "--episodes", "16", "--seed", "0", "--horizon", "10",
                 "--out", str(out)]) == 0
    assert {"config.json", "state.pt", "curve.csv"} <= {p.name for p in out.iterdir()}
    cfg = json.loads((out / "config.json").read_text())
    assert cfg["config"]["seed"] == 0 and cfg["config"]["preset"] == "fig4-nh1" and cfg["code_version"]
    curve = read_csv(out / "curve.csv")
    assert len(curve) == 16 and "system_score_mean20" in curve[0]
    # 16 episodes of 10 steps store 160 transitions, under the default learner's learning_starts: said, not refused
    assert capsys.readouterr().err.splitlines()[0] == (
        "htlab train: warning: learner.learning_starts 1000 is more than the 160 transitions per agent that 16 "
        "episodes of horizon 10 store: no gradient update, the networks keep their initial weights (train more "
        "episodes or lower learner.learning_starts)")
    assert main(["evaluate", str(out), "--trials", "50", "--sudden-event", "5", "--deadline", "10"]) == 0
    printed = capsys.readouterr().out
    assert "team" in printed and "random" in printed and "stay" in printed
    assert "of planner" in printed and "planner: knows the model, decides from its own belief" in printed
    rows = read_csv(out / "evaluation.csv")  # one row per trial and policy, as the API's download
    assert list(rows[0]) == ["policy", "trial", "score", "completion_step", "failed", "completion_score"]
    assert [r["policy"] for r in rows[::50]] == ["team", *sorted(ALL_BASELINES)] and len(rows) == 50 * 6
    summary = json.loads((out / "evaluation.json").read_text())
    assert summary["protocol"]["sudden_event"] == 5 and set(summary["baselines"]) == set(ALL_BASELINES)
    assert summary["team"]["trials"] == 50 and summary["planner"]["method"] == "exact"
    planner = [float(r["score"]) for r in rows if r["policy"] == "planner"]
    assert sum(planner) / 50 == pytest.approx(summary["baselines"]["planner"]["mean"])
    assert summary["team"]["planner_fraction"] is not None


def test_the_cli_writes_csv_with_the_one_writer(tmp_path):
    """htlab train / evaluate write their CSV files through server/csvout.py: formulas neutralised, the header
    too; numbers and booleans as the API's downloads write them."""
    assert cmd_train.write_csv is csvout.write_csv
    path = csvout.write_csv(tmp_path / "x.csv", [{"=cmd": "=1+1", "n": -1.5, "ok": True, "none": None}])
    rows = read_csv(path)
    assert rows == [{"'=cmd": "'=1+1", "n": "-1.5", "ok": "true", "none": ""}]
    assert not list(tmp_path.glob("*.tmp"))
    assert csvout.write_csv(tmp_path / "empty.csv", []).read_text() == ""


def test_train_resume_extends_the_run(tmp_path):
    out = tmp_path / "run"
    assert main(["train", "--preset", "firefighting-classic", "--episodes", "8", "--out", str(out)]) == 0
    assert main(["train", "--preset", "firefighting-classic", "--episodes", "8", "--out", str(out)]) == 2
    assert main(["train", "--resume", "--episodes", "16", "--out", str(out)]) == 0
    assert len(read_csv(out / "curve.csv")) == 16


def test_train_from_config_file_and_bad_values(tmp_path, capsys):
    conf = tmp_path / "c.json"
    conf.write_text(json.dumps({"scenario": {"houses": 2, "horizon": 5},
                                "team": {"agents": [{"fire": 3, "rescue": 1}, {"fire": 1, "rescue": 3}]},
                                "episodes": 8, "learner": {"num_envs": 4}}))
    assert main(["train", "--config", str(conf), "--out", str(tmp_path / "r")]) == 0
    conf.write_text(json.dumps({"scenario": {}, "team": {"agents": [{"fire": 9}]}}))
    assert main(["train", "--config", str(conf), "--out", str(tmp_path / "bad")]) == 2
    err = capsys.readouterr().err
    assert "team.agents[0].fire" in err and "0..5" in err
    conf.write_text(json.dumps({"team": {"agents": [{"fire": 1}]}}))
    assert main(["train", "--config", str(conf), "--out", str(tmp_path / "bad")]) == 2
    assert "config.scenario: is required" in capsys.readouterr().err
    assert main(["evaluate", str(tmp_path / "missing")]) == 2


def test_console_script_progress_lines_when_not_a_tty(tmp_path):
    out = tmp_path / "run"
    proc = subprocess.run([sys.executable, "-m", "server.cli", "train", "--preset", "fig4-nh0", "--episodes", "16",
                           "--horizon", "5", "--out", str(out)], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert "16/16 ep (100%" in proc.stderr


@pytest.mark.slow
def test_reproduce_tiny_writes_all_three_files(tmp_path):
    out = tmp_path / "rep"
    assert main(["reproduce", "--quick", "--episodes", "8", "--seeds", "1", "--trials", "16", "--out", str(out)]) == 0
    res = json.loads((out / "results.json").read_text())
    assert [c["id"] for c in res["claims"]] == ["C1", "C2", "C3", "C4", "C5", "C6"]
    assert set(res["studies"]) == {"fig4a", "fig4b", "fig5a", "fig5b", "fig6", "fig7", "fig8"}
    md = (out / "report.md").read_text()
    assert "| C6 |" in md
    page = (out / "report.html").read_text()
    assert "<script>" in page and "<script src=" not in page and page.count("plotly-graph-div") >= 10
