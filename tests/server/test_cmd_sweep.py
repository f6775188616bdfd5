"""`htlab sweep` as a user runs it: --vary lists and lo:hi:n ranges, --agents per field, a grid, the table,
summary.json and one CSV per chart; a bad flag is one line naming the field."""

from __future__ import annotations

import csv
import json

import pytest

from core.experiments import sweep
from core.spec.specs import SpecError
from server.cli import main
from server.cli.sweep import parse_values


def test_values_lists_and_ranges():
    assert parse_values("theta", "0.5, 1,2 ,5", "v") == [0.5, 1, 2, 5]
    assert parse_values("theta", "0.5:5:4", "v") == [0.5, 2.0, 3.5, 5.0]
    assert parse_values("horizon", "10:30:3", "v") == [10, 20, 30] and all(
        isinstance(x, int) for x in parse_values("horizon", "10:30:3", "v"))
    assert parse_values("theta", "rational,2", "v") == [None, 2]
    assert parse_values("comm.channel", "all,ring", "v") == ["all", "ring"]
    assert parse_values("theta", "1:1:1", "v") == [1.0]
    for field, text in (("horizon", "10:20:4"), ("theta", "1:2"), ("theta", "1:2:x"), ("theta", "1:5:17")):
        with pytest.raises(SpecError) as e:
            parse_values(field, text, "--vary[0]")
        assert e.value.field == "--vary[0]"


def test_a_grid_from_the_command_line(tmp_path, capsys):
    out = tmp_path / "grid"
    assert main(["sweep", "--preset", "fig4-nh1", "--vary", "theta=0.5:5:2", "--agents", "0", "--vary",
                 "horizon=5,10", "--seeds", "1", "--episodes", "8", "--trials", "10", "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    summary = json.loads((out / "summary.json").read_text())
    assert summary["shape"] == [2, 2] and summary["runs_total"] == 4
    assert [a["label"] for a in summary["vary"]] == ["theta[0]", "horizon"]
    labels = [p["label"] for p in summary["points"]]
    assert labels == ["theta[0]=0.5, horizon=5", "theta[0]=0.5, horizon=10", "theta[0]=5, horizon=5",
                      "theta[0]=5, horizon=10"]
    assert all(lab[:28] in printed for lab in labels) and "4 runs (4 points x 1 seeds" in printed
    assert summary["grid"]["x"] == ["0.5", "5"] and summary["grid"]["y"] == ["5", "10"]
    for chart in sweep.CHARTS:
        with open(out / f"{chart}.csv", newline="") as f:
            rows = list(csv.DictReader(f))
        assert rows and rows[0]["point"] == labels[0] and rows[0]["theta[0]"] == "0.5"


def test_a_bad_flag_is_one_line_naming_the_field(tmp_path, capsys):
    args = ["sweep", "--preset", "fig4-nh1", "--episodes", "8", "--out", str(tmp_path / "x")]
    for extra, field in ((["--vary", "theta=1,-2"], "vary[0].values[1]"), (["--vary", "colour=1"], "vary[0].field"),
                         (["--vary", "theta=1", "--agents", "7"], "vary[0].agents[0]"),
                         (["--vary", "theta"], "--vary[0]"),
                         (["--vary", "theta=1", "--vary", "u=0", "--agents", "0", "--agents", "1", "--agents", "2"],
                          "--agents")):
        assert main(args + extra) == 2
        err = capsys.readouterr().err.strip()
        assert err.startswith(f"htlab sweep: {field}: ") and "\n" not in err, err
    assert not (tmp_path / "x").exists()


def test_worker_processes_give_the_same_sweep(tmp_path):
    args = ["sweep", "--preset", "fig4-nh1", "--vary", "theta=0.5,5", "--agents", "0", "--seeds", "2",
            "--episodes", "8", "--trials", "10"]
    summaries = []
    for w in ("1", "2"):
        assert main([*args, "--workers", w, "--out", str(tmp_path / w)]) == 0
        summary = json.loads((tmp_path / w / "summary.json").read_text())
        summary.pop("meta")
        summaries.append(summary)
    assert summaries[0] == summaries[1]
    assert (tmp_path / "1" / "score.csv").read_text() == (tmp_path / "2" / "score.csv").read_text()
