"""Run ``spartn`` the way a user does (``main()``, which turns bad input into one line and an exit code)."""

from __future__ import annotations

import sys

from spartn.cli import main


def run_main(monkeypatch, capsys, *args) -> tuple[int, str, str]:
    """``spartn ARGS…`` in-process: (exit code, stdout, stderr); 0 when ``main()`` returns without exiting."""
    monkeypatch.setattr(sys, "argv", ["spartn", *map(str, args)])
    code = 0
    try:
        main()
    except SystemExit as exit_:
        code = exit_.code or 0
    out, err = capsys.readouterr()
    return code, out, err
