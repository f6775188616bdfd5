"""`htlab model`: the tables as JSON in the documented shape, MADP's numbers, readable text."""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from core.model.table_views import model_json, model_text
from core.model.tables import build_tables
from core.spec.presets import DISASTER_RELIEF, FIREFIGHTING_CLASSIC, PRESETS
from server.cli import model as cmd_model

ROOT = Path(__file__).resolve().parents[2]


def parse(argv):
    parser = argparse.ArgumentParser(prog="htlab")
    sub = parser.add_subparsers(dest="command", required=True)
    cmd_model.add_parser(sub)
    return parser.parse_args(argv)


def fire_entry(data, k, nb):
    (e,) = [e for e in data["transition"]["fire"] if e["joint_capability"] == k and e["neighbour_burning"] is nb]
    return e["matrix"]


def test_firefighting_classic_json_shows_madps_numbers(capsys):
    args = parse(["model", "--preset", "firefighting-classic", "--json"])
    assert args.func is cmd_model.run
    assert cmd_model.run(args) == 0
    data = json.loads(capsys.readouterr().out)
    assert set(data) == {"transition", "observation", "communication", "initial", "scenario"}
    ks = sorted({e["joint_capability"] for e in data["transition"]["fire"]})
    assert ks == list(range(11))
    assert fire_entry(data, 0, True) == [[0.2, 0.8, 0.0], [0.0, 0.2, 0.8], [0.0, 0.0, 1.0]]
    assert fire_entry(data, 0, False) == [[1.0, 0.0, 0.0], [0.0, 0.6, 0.4], [0.0, 0.0, 1.0]]
    assert fire_entry(data, 1, True) == [[1.0, 0.0, 0.0], [0.6, 0.4, 0.0], [0.0, 0.6, 0.4]]
    assert fire_entry(data, 1, False) == [[1.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]
    for k in range(2, 11):
        for nb in (False, True):
            assert fire_entry(data, k, nb) == [[1.0, 0.0, 0.0]] * 3
    assert "rescue" not in data["transition"]
    (obs,) = data["observation"].values()
    assert list(data["observation"]) == ["fire"]
    for e in obs:
        assert e["outcomes"] == ["NoFlames", "Flames"]
        assert e["matrix"] == [[0.8, 0.2], [0.5, 0.5], [0.2, 0.8]]
    assert data["initial"] == {"fire": [pytest.approx(1 / 3)] * 3}
    assert data["scenario"]["system_reward"] == "negative_fire" and data["scenario"]["discount"] == 1.0


def test_disaster_relief_json_shape_matches_tables():
    data = json.loads(json.dumps(model_json(DISASTER_RELIEF, 3)))  # JSON-able
    t = build_tables(DISASTER_RELIEF, 3)
    fire = data["transition"]["fire"]
    assert {(e["joint_capability"], e["neighbour_burning"]) for e in fire} == {
        (k, b) for k in range(16) for b in (False, True)}
    for e in fire:
        np.testing.assert_allclose(e["matrix"], t.fire[e["joint_capability"], int(e["neighbour_burning"])],
                                   atol=1e-12)
    rescue = data["transition"]["rescue"]
    assert len(rescue) == 16 * 5
    for e in rescue:
        np.testing.assert_allclose(e["matrix"], t.rescue[e["joint_capability"], e["fire_level"]], atol=1e-12)
    for d in ("fire", "rescue"):
        assert [e["sensing"] for e in data["observation"][d]] == list(range(6))
        for e in data["observation"][d]:
            np.testing.assert_allclose(np.array(e["matrix"]).sum(1), 1.0)
            assert len(e["outcomes"]) == 5
            assert e["matrix"][2][2] == pytest.approx(0.5 + 0.09 * e["sensing"])
    comm = data["communication"]
    assert [c["comm"] for c in comm] == list(range(6))
    for c in comm:
        assert c["intact"] == pytest.approx(0.5 + 0.09 * c["comm"])
        assert c["intact"] + c["corrupted"] + c["lost"] == pytest.approx(1.0)
    # One agent still shows joint capability 0..10.
    assert max(e["joint_capability"] for e in model_json(DISASTER_RELIEF, 1)["transition"]["fire"]) == 10


def test_text_rendering(capsys):
    assert cmd_model.run(parse(["model", "--preset", "disaster-relief"])) == 0
    out = capsys.readouterr().out
    assert "Transition, fire" in out and "Transition, rescue" in out and "Communication" in out
    assert "k = 10, neighbour burning: yes" in out
    text = model_text(FIREFIGHTING_CLASSIC, 2)
    assert "NoFlames" in text and "0.200" in text and "0.800" in text and "sensing 0..5" in text


def test_every_preset_renders(capsys):
    for name in PRESETS:
        assert cmd_model.run(parse(["model", "--preset", name, "--json"])) == 0
        json.loads(capsys.readouterr().out)


def test_unknown_preset_is_a_clear_error(capsys):
    assert cmd_model.run(parse(["model", "--preset", "nope"])) == 2
    err = capsys.readouterr().err
    assert "unknown 'nope'" in err and "firefighting-classic" in err
    assert cmd_model.run(parse(["model", "--agents", "0"])) == 2


def test_python_dash_m():
    out = subprocess.run([sys.executable, "-m", "server.cli.model", "--preset", "firefighting-classic", "--json"],
                         capture_output=True, text=True, cwd=ROOT, check=True).stdout
    assert fire_entry(json.loads(out), 0, True)[0] == [0.2, 0.8, 0.0]


def test_htlab_model_through_the_cli(capsys):
    from server import cli

    assert cli.main(["model", "--preset", "firefighting-classic", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert fire_entry(data, 1, True)[1] == [0.6, 0.4, 0.0]
    assert data["observation"]["fire"][0]["matrix"][0] == [0.8, 0.2]
