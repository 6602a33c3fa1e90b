"""Copy a run's Table 1 from its ``results.md`` into the README, between the results markers.

    python scripts/readme_table.py docs/runs/paper-lite            # rewrite README.md's results table
    python scripts/readme_table.py docs/runs/paper-lite --check    # exit 1 if README.md differs from the run

The README's table is then regenerated, never hand-copied. ``RUN_DIR/results.md`` is what
``spartn.experiments.report`` writes; ``RUN_DIR/command.txt`` (optional, see docs/runs/README.md) is the command
that produced the run, quoted above the table.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

BEGIN, END = "<!-- results:begin -->", "<!-- results:end -->"
README = Path(__file__).resolve().parents[1] / "README.md"


def section_table(text: str, title: str) -> list[str]:
    """The markdown table (its ``|`` lines) of the ``## title`` section of ``text``; ValueError if none."""
    lines = text.splitlines()
    try:
        start = lines.index(f"## {title}")
    except ValueError:
        raise ValueError(f"no '## {title}' section") from None
    table = []
    for line in lines[start + 1 :]:
        if line.startswith("## "):
            break
        if line.startswith("|"):
            table.append(line)
        elif table:
            break
    if not table:
        raise ValueError(f"'## {title}' has no table")
    return table


def table_block(run_dir, readme_dir, sections=("Table 1",)) -> str:
    """The text that goes between the markers: the source line, results.md's description line, the tables."""
    run_dir = Path(run_dir)
    results = run_dir / "results.md"
    if not results.is_file():
        raise ValueError(f"{results}: no such file")
    text = results.read_text()
    rel = Path(os.path.relpath(results.resolve(), Path(readme_dir).resolve())).as_posix()
    source = f"From [`{rel}`]({rel})"
    command = run_dir / "command.txt"
    if command.is_file() and command.read_text().strip():
        source += f" (`{command.read_text().strip().splitlines()[0]}`)"
    out = [source + "."]
    out += [line for line in text.splitlines() if line.startswith("Success rate")][:1]
    for title in sections:
        try:
            out += [""] + section_table(text, title)
        except ValueError as err:
            raise ValueError(f"{results}: {err}") from None
    return "\n".join(out)


def replace_block(readme_text: str, block: str) -> str:
    """``readme_text`` with everything between the two markers replaced by ``block``."""
    i, j = readme_text.find(BEGIN), readme_text.find(END)
    if i < 0 or j < i or readme_text.count(BEGIN) != 1 or readme_text.count(END) != 1:
        raise ValueError(f"needs exactly one '{BEGIN}' followed by one '{END}'")
    return readme_text[: i + len(BEGIN)] + "\n" + block + "\n" + readme_text[j:]


def update_readme(run_dir, readme=README, sections=("Table 1",), check: bool = False) -> bool:
    """Rewrite ``readme``'s results table from ``run_dir``; returns whether it changed (``check``: only tell)."""
    readme = Path(readme)
    old = readme.read_text()
    block = table_block(run_dir, readme.parent, sections)
    try:
        new = replace_block(old, block)
    except ValueError as err:
        raise ValueError(f"{readme}: {err}") from None
    if new != old and not check:
        tmp = readme.with_name(f".{readme.name}.tmp-{os.getpid()}")
        tmp.write_text(new)
        os.replace(tmp, readme)
    return new != old


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run_dir", type=Path, help="a run folder holding results.md (e.g. docs/runs/paper-lite)")
    ap.add_argument("--readme", type=Path, default=README)
    ap.add_argument("--section", action="append", help="results.md section to copy (default: Table 1)")
    ap.add_argument("--check", action="store_true", help="change nothing; exit 1 if the README differs")
    args = ap.parse_args(argv)
    try:
        changed = update_readme(args.run_dir, args.readme, tuple(args.section or ("Table 1",)), args.check)
    except (ValueError, OSError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    if args.check:
        print(f"{args.readme}: {'differs from' if changed else 'matches'} {args.run_dir / 'results.md'}")
        return int(changed)
    print(f"{args.readme}: {'rewrote the results table' if changed else 'already up to date'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
