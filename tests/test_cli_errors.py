"""Usage errors from the command parser are one ``error:`` line with exit 2, like every other error (issue 22);
``--help`` and a bare ``spartn`` still print typer's full help."""

from __future__ import annotations

import subprocess
import sys

import pytest

from tests.cli_run import run_main as _main


@pytest.mark.parametrize("args, expected", [
    (("collect", "--episodes", "-3"), "error: Invalid value for '--episodes': "),
    (("collect", "--bogus"), "error: No such option: --bogus"),
    (("augment", "x.hdf5", "--n-aug", "many"), "error: Invalid value for '--n-aug': "),
    (("validate",), "error: Missing argument 'file'."),
    (("frobnicate",), "error: No such command 'frobnicate'."),
])
def test_usage_errors_are_one_line(monkeypatch, capsys, tmp_path, args, expected):
    monkeypatch.chdir(tmp_path)
    code, out, err = _main(monkeypatch, capsys, *args)
    lines = err.strip().splitlines()
    assert code == 2 and len(lines) == 1 and out == "", err
    assert lines[0].startswith(expected) and lines[0].endswith("--help)")
    assert "╭" not in err and "Usage:" not in err
    assert list(tmp_path.iterdir()) == []  # nothing written (collect's demos.hdf5 default included)


def test_help_is_intact(monkeypatch, capsys):
    code, out, err = _main(monkeypatch, capsys, "collect", "--help")
    assert code == 0 and "--episodes" in out and "Usage:" in out and err == ""
    code, out, err = _main(monkeypatch, capsys)
    assert code == 2 and "Usage:" in out + err and "collect" in out + err  # bare `spartn`: the command list


def test_the_installed_entry_point_too():
    proc = subprocess.run([sys.executable, "-c", "from spartn.cli import main; main()", "collect", "--episodes",
                           "-3"], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2 and len(proc.stderr.strip().splitlines()) == 1, proc.stderr
    assert proc.stderr.startswith("error: Invalid value for '--episodes'")
