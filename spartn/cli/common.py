"""The typer app, the ``bench`` group and the small helpers every command module shares."""

from __future__ import annotations

import typer

from spartn.errors import SpartnInputError

app = typer.Typer(
    name="spartn",
    help="SPARTN: NeRF-based corrective augmentation for eye-in-hand behaviour cloning.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)
bench_app = typer.Typer(help="Benchmarks that print measured numbers (JSON with --json).", no_args_is_help=True)
app.add_typer(bench_app, name="bench")


def fail(message: str, code: int = 2):
    typer.echo(f"error: {message}", err=True)
    raise typer.Exit(code)


def parse_range(text: str | None, n: int | None = None) -> list[int] | None:
    """``"0-9"`` → [0..9], ``"3"`` → [3], ``"1,4,7-8"`` → [1, 4, 7, 8]; None → None (all)."""
    if text is None or text == "all":
        return None
    out: list[int] = []
    try:
        for part in text.split(","):
            if "-" in part:
                a, b = part.split("-", 1)
                out.extend(range(int(a), int(b) + 1))
            else:
                out.append(int(part))
    except ValueError:
        raise SpartnInputError(f"bad range {text!r} (expected e.g. 0-9 or 1,4,7-8)") from None
    if n is not None and any(i < 0 or i >= n for i in out):
        raise SpartnInputError(f"range {text!r} outside 0-{n - 1}")
    return out
