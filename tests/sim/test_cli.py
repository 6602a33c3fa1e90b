"""``spartn collect`` / ``spartn eval`` are thin shells: they write valid files and reject bad input."""

from __future__ import annotations

import json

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
    assert len(json.loads((tmp_path / "ev" / "results.json").read_text())["trials"]) == 2


def test_bad_object_set_is_an_input_error(tmp_path):
    r = CliRunner().invoke(app, ["collect", "--objects", "nonsense", "--out", str(tmp_path / "x.hdf5")])
    assert isinstance(r.exception, SpartnInputError)
    r = CliRunner().invoke(app, ["eval", "--policy", str(tmp_path / "missing.pt")])
    assert isinstance(r.exception, SpartnInputError)
