"""The experiment command (issue 8): the whole pipeline of a profile."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from spartn.cli.common import SpartnInputError, app


@app.command()
def experiment(
    profile: Annotated[str, typer.Argument(help="quick | paper-lite | paper, or a .toml path.")] = "quick",
    out: Annotated[Path | None, typer.Option(help="Run folder (default runs/<profile>).")] = None,
    set_: Annotated[list[str] | None, typer.Option("--set", help="Override: section.key=value.")] = None,
    force: Annotated[list[str] | None, typer.Option(help="Redo a stage: collect, nerf, augment, …")] = None,
    workers: Annotated[int | None, typer.Option(help="Local worker processes (default: the profile's).")] = None,
    ray: Annotated[str | None, typer.Option(
        help="'local' or a Ray address for collect/NeRF/augment/train/DAgger/eval jobs.")] = None,
    device: Annotated[str | None, typer.Option(
        help="cpu, cuda, cuda:1 or auto for NeRF fitting/rendering and BC/DAgger training (sets nerf.device and "
             "train.device; default: the profile's).")] = None,
    quiet: Annotated[bool, typer.Option(help="No progress output.")] = False,
):
    """Run (or resume) the whole pipeline of a profile and print the results table (Table 1 layout)."""
    from spartn.experiments import run_experiment

    try:
        run_out = out or Path("runs") / Path(profile).stem
        run_experiment(profile, run_out, overrides=set_ or [], force=force or (), workers=workers,
                       ray_address=ray, quiet=quiet, device=device)
    except ValueError as err:
        if type(err) is not ValueError:
            raise
        raise SpartnInputError(str(err)) from None
    typer.echo((run_out / "results.md").read_text())
    typer.echo(f"report: {run_out / 'results.md'}, {run_out / 'results.json'}, {run_out / 'report'}/")


@app.command()
def compare(
    rows: Annotated[list[str], typer.Argument(
        help="NAME=FOLDER, one per row: a method folder with seed_<s>/<set>/results.json (RUN/eval/bc, or "
             "spartn eval outputs laid out so).")],
    pair: Annotated[list[str] | None, typer.Option(
        help="A:B, report A − B (repeatable; default: every row against the first).")] = None,
    set_: Annotated[list[str] | None, typer.Option(
        "--set", help="Held-out set to compare (repeatable; default: every set evaluated).")] = None,
    json_out: Annotated[Path | None, typer.Option("--json", help="Also write the numbers to this JSON file.")] = None,
):
    """Compare evaluations across runs: success per row (mean ± SE over seeds) and paired Δ [95 % CI]."""
    import json

    from spartn.atomic import atomic_path
    from spartn.experiments.compare import compare as compare_rows
    from spartn.experiments.compare import markdown

    named: dict[str, Path] = {}
    for text in rows:
        name, sep, folder = text.partition("=")
        if not sep or not name or not folder:
            raise SpartnInputError(f"compare: row {text!r} is not NAME=FOLDER")
        if name in named:
            raise SpartnInputError(f"compare: row name {name!r} given twice")
        named[name] = Path(folder)
    pairs = None
    if pair:
        pairs = []
        for text in pair:
            a, sep, b = text.partition(":")
            if not sep or not a or not b:
                raise SpartnInputError(f"compare: --pair {text!r} is not A:B")
            pairs.append((a, b))
    result = compare_rows(named, pairs, set_ or None)
    typer.echo(markdown(result), nl=False)
    if json_out is not None:
        with atomic_path(json_out) as tmp:
            tmp.write_text(json.dumps(result, indent=1))
        typer.echo(f"wrote {json_out}")
