"""``spartn`` command line: a thin typer shell over the library functions of each stage.

Every command imports its stage lazily so ``spartn --help`` stays fast. Library errors that describe bad
input (``DatasetError``, ``SpartnInputError``) become one line on stderr and exit code 2.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Annotated

import typer

app = typer.Typer(
    name="spartn",
    help="SPARTN: NeRF-based corrective augmentation for eye-in-hand behaviour cloning.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)
bench_app = typer.Typer(help="Benchmarks that print measured numbers (JSON with --json).", no_args_is_help=True)
app.add_typer(bench_app, name="bench")


class SpartnInputError(ValueError):
    """Bad user input outside a dataset file (a flag, a path, a range): reported as one line, exit 2."""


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


# ----------------------------------------------------------------------------------------- data (issue 2)
@app.command()
def validate(file: Annotated[Path, typer.Argument(help="A DESIGN §3 dataset (original or augmented).")]):
    """Check every rule of the dataset layout; print a one-line verdict (exit 2 on the first broken rule)."""
    from spartn.data import validate as validate_file

    summary = validate_file(file)
    kind = "augmented set" if summary["augmented"] else "dataset"
    typer.echo(
        f"ok: {file}: {kind}, {summary['demos']} demos, {summary['steps']} steps, "
        f"{summary['height']}x{summary['width']} images"
    )


@app.command()
def info(
    file: Annotated[Path, typer.Argument(help="A DESIGN §3 dataset.")],
    as_json: Annotated[bool, typer.Option("--json", help="Print JSON instead of a table.")] = False,
):
    """Summarise a dataset: demos, steps, image size, success rate, objects."""
    from rich.console import Console
    from rich.table import Table

    from spartn.data import validate as validate_file

    s = validate_file(file)
    if as_json:
        typer.echo(json.dumps({k: v for k, v in s.items()}, default=str))
        return
    table = Table(title=str(file), show_header=False)
    rate = "unknown" if s["success_rate"] is None else f"{100 * s['success_rate']:.1f}%"
    rows = [
        ("kind", "augmented" if s["augmented"] else "demonstrations"),
        ("demos", str(s["demos"])),
        ("steps", str(s["steps"])),
        ("image size", f"{s['height']}x{s['width']}"),
        ("success rate", rate),
        ("objects", f"{len(s['objects'])}: " + ", ".join(s["objects"][:8]) + (" ..." if len(s["objects"]) > 8 else "")),
    ]
    for key in ("synthesizer", "alpha", "beta", "n_aug", "seed"):
        if key in s["attrs"]:
            rows.append((key, str(s["attrs"][key])))
    for k, v in rows:
        table.add_row(k, v)
    Console().print(table)


@app.command("export-transforms")
def export_transforms(
    file: Annotated[Path, typer.Argument(help="A DESIGN §3 dataset.")],
    demo: Annotated[int, typer.Option(help="Demo index.")] = 0,
    out: Annotated[Path, typer.Option(help="Output folder (transforms.json + images/ + mask.png).")] = Path(
        "transforms"
    ),
):
    """Export one demo as a nerfstudio/instant-ngp transforms.json folder (OpenGL c2w)."""
    from spartn.data.transforms_json import export_demo

    path = export_demo(file, demo, out)
    typer.echo(f"wrote {path}")


# ------------------------------------------------------------------------------- sim + eval (issue 3)
# --- sim commands ---
# --- end sim ---

# ------------------------------------------------------------------------------------- nerf (issue 4)
# --- nerf commands ---
# --- end nerf ---

# --------------------------------------------------------------------------------- augment (issue 5)
# --- augment commands ---
# --- end augment ---

# ---------------------------------------------------------------------------------- policy (issue 6)
# --- policy commands ---
# --- end policy ---

# ----------------------------------------------------------------------------------- poses (issue 7)
# --- poses commands ---
# --- end poses ---

# ----------------------------------------------------------------------------- experiments (issue 8)
# --- experiment commands ---
# --- end experiment ---


def main() -> None:
    """Entry point: run the app, turning input errors into one line and exit code 2 (no traceback)."""
    from spartn.data.schema import DatasetError

    try:
        app()
    except (DatasetError, SpartnInputError) as err:
        typer.echo(f"error: {err}", err=True)
        sys.exit(2)
    except FileNotFoundError as err:
        typer.echo(f"error: {err.filename or err}: no such file", err=True)
        sys.exit(2)


if __name__ == "__main__":
    main()
