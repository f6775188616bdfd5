"""`htlab search --config SPACE.json --out DIR`: the pipeline in-process, its table and files."""

from __future__ import annotations

import json

from server_helpers import FAST, parse_csv

from server.cli import build_parser

SPACE = {"team_size": 2, "ranges": {"fire": [0, 3], "rescue": [0, 3]}, "budget": {"mean": {"fire": 1.5, "rescue": 1.5}},
         "horizon": 5, "top": 2, "random": 1, "seeds": 2, "episodes": 16, "trials": 20, "learner": FAST["learner"]}


def _run(argv) -> int:
    args = build_parser().parse_args(argv)
    return args.func(args)


def test_search_writes_the_table_and_files(tmp_path, capsys):
    cfg = tmp_path / "space.json"
    cfg.write_text(json.dumps(SPACE))
    assert _run(["search", "--config", str(cfg), "--out", str(tmp_path / "out"), "--quiet"]) == 0
    out = capsys.readouterr().out
    res = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert len(res["ranked"]) == 8 and "Spearman" in out
    for r in res["ranked"]:
        assert f"{r['potential']:.4f}" in out
    rows = parse_csv((tmp_path / "out" / "ranked.csv").read_text())
    assert [int(x["rank"]) for x in rows] == list(range(1, 9))
    assert sum(1 for x in rows if x["selected"]) == 3
    assert len(parse_csv((tmp_path / "out" / "pareto.csv").read_text())) == 3


def test_bad_space_is_one_line_naming_the_field(tmp_path, capsys):
    cfg = tmp_path / "space.json"
    cfg.write_text(json.dumps({**SPACE, "budget": {"mean": {"fire": 1.2}}}))
    assert _run(["search", "--config", str(cfg), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("htlab search: budget.mean.fire:") and "\n" not in err
