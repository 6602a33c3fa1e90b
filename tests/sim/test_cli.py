"""``spartn collect`` / ``spartn eval`` are thin shells: they write valid files and reject bad input."""

from __future__ import annotations

import json

import pytest
from typer.testing import CliRunner

from spartn.cli import SpartnInputError, app
from spartn.data import validate


def test_collect_and_eval_commands(tmp_path):
    runner = CliRunner()
    out = tmp_path / "d.hdf5"
    r = runner.invoke(app, ["collect", "--objects", "random_010", "--episodes", "1", "--seed", "0", "--out", str(out),
                            "--image-size", "64", "--quiet"])
    assert r.exit_code == 0, r.output
    assert validate(out)["height"] == 64
    r = runner.invoke(app, ["eval", "--policy", "random", "--objects", "cube", "--trials", "2", "--out",
                            str(tmp_path / "ev"), "--quiet"])
    assert r.exit_code == 0, r.output
    assert "success rate: 0.0%" in r.output
    trials = json.loads((tmp_path / "ev" / "results.json").read_text())["trials"]
    assert len(trials) == 2
    # The policy's first close is recorded; on the bundled benchmark (close="policy") it ends the episode.
    assert all(t["first_close"] is None and t["steps"] == 40 or t["steps"] == t["first_close"] + 1 for t in trials)


def test_bad_object_set_is_an_input_error(tmp_path):
    r = CliRunner().invoke(app, ["collect", "--objects", "nonsense", "--out", str(tmp_path / "x.hdf5")])
    assert isinstance(r.exception, SpartnInputError)
    r = CliRunner().invoke(app, ["eval", "--policy", str(tmp_path / "missing.pt")])
    assert isinstance(r.exception, SpartnInputError)


@pytest.mark.parametrize("args, message", [
    (["collect", "--objects", "robosuite:Lift,duck"], "runs alone"),
    (["collect", "--objects", "robosuite:Stack"], "robosuite tasks are Lift, PickPlaceCan"),
    (["collect", "--objects", "robosuite:Lift", "--close", "env"], "robosuite has no close where a close lifts"),
    (["eval", "--objects", "robosuite:Lift", "--close", "env"], "robosuite has no close where a close lifts"),
    (["eval", "--objects", "robosuite:PickPlaceCan", "--close", "depth"], "only on Lift"),
    (["collect", "--objects", "robosuite:Lift", "--expert", "capped"], "one expert, robosuite-scripted"),
    (["collect", "--objects", "robosuite:Lift", "--depth"], "RGB only"),
    (["collect", "--objects", "duck", "--dart", "--dart-steps", "9-3"], "one window FIRST-LAST"),
    (["collect", "--objects", "duck", "--dart", "--dart-steps", "1,4"], "one window FIRST-LAST"),
    (["collect", "--objects", "duck", "--scan", "26"], "--scan: need 0 <= K <= 25 views, got 26"),
    (["collect", "--objects", "robosuite:Lift", "--scan", "3"], "--scan: robosuite collections have no pre-demo"),
])
def test_robosuite_and_dart_window_input_errors(tmp_path, args, message):
    """Refused before a scene is built (none of these needs robosuite installed), and nothing is written."""
    r = CliRunner().invoke(app, [*args, "--out", str(tmp_path / "x")])
    assert isinstance(r.exception, SpartnInputError) and message in str(r.exception), r.output
    assert list(tmp_path.iterdir()) == []


def test_a_robosuite_task_without_the_extra_names_the_install(tmp_path):
    import importlib.util

    if importlib.util.find_spec("robosuite") is not None:
        pytest.skip("robosuite is installed here")
    r = CliRunner().invoke(app, ["collect", "--objects", "robosuite:Lift", "--out", str(tmp_path / "x.hdf5")])
    assert isinstance(r.exception, SpartnInputError)
    assert "bash scripts/bootstrap.sh --robosuite" in str(r.exception)
    assert not (tmp_path / "x.hdf5").exists()
