"""scripts/readme_table.py: the README's results table is copied from a run's results.md, not by hand."""

import importlib.util
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
_spec = importlib.util.spec_from_file_location("readme_table", ROOT / "scripts" / "readme_table.py")
readme_table = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(readme_table)

RESULTS_MD = """# spartn experiment: tiny

Success rate (%), mean ± standard error over 2 policy seed(s); 3 trials per held-out object, identical scene seeds.

## Table 1

| Method | Input | held-out OOD (paper: YCB) |
|---|---|---|
| bc | RGB | 50.0 ± 5.0 |
| spartn | RGB | 60.0 ± 2.5 |

## Diagnostics

| Method | capped, heldout-ood |
|---|---|
| bc | 10 % |

## Where the time went

| stage | wall seconds | what |
|---|---|---|
| collect | 1.5 | |
"""

README_MD = """# project

Intro text.

<!-- results:begin -->
| old | table |
|---|---|
<!-- results:end -->

Text after.
"""


def _run(tmp_path, command=None):
    run = tmp_path / "docs" / "runs" / "tiny"
    run.mkdir(parents=True)
    (run / "results.md").write_text(RESULTS_MD)
    if command:
        (run / "command.txt").write_text(command + "\n")
    readme = tmp_path / "README.md"
    readme.write_text(README_MD)
    return run, readme


def test_rewrites_only_the_block_between_the_markers(tmp_path):
    run, readme = _run(tmp_path, command="spartn experiment tiny --out runs/tiny")
    assert readme_table.update_readme(run, readme) is True
    expected_block = (
        "From [`docs/runs/tiny/results.md`](docs/runs/tiny/results.md) (`spartn experiment tiny --out runs/tiny`).\n"
        "Success rate (%), mean ± standard error over 2 policy seed(s); 3 trials per held-out object, identical "
        "scene seeds.\n"
        "\n"
        "| Method | Input | held-out OOD (paper: YCB) |\n"
        "|---|---|---|\n"
        "| bc | RGB | 50.0 ± 5.0 |\n"
        "| spartn | RGB | 60.0 ± 2.5 |"
    )
    assert readme.read_text() == README_MD.replace("| old | table |\n|---|---|", expected_block)
    # A second run changes nothing, and --check then reports a match.
    assert readme_table.update_readme(run, readme) is False
    assert readme_table.main([str(run), "--readme", str(readme), "--check"]) == 0


def test_check_reports_a_stale_table_without_writing(tmp_path):
    run, readme = _run(tmp_path)
    assert readme_table.main([str(run), "--readme", str(readme), "--check"]) == 1
    assert readme.read_text() == README_MD


def test_other_sections_on_request(tmp_path):
    run, readme = _run(tmp_path)
    readme_table.update_readme(run, readme, sections=("Table 1", "Diagnostics"))
    text = readme.read_text()
    assert "| bc | 10 % |" in text and "| collect | 1.5 | |" not in text
    assert "From [`docs/runs/tiny/results.md`](docs/runs/tiny/results.md)." in text  # no command.txt: no command


@pytest.mark.parametrize("breakage", ["no-markers", "no-results", "no-table-1"])
def test_bad_input_exits_2_and_leaves_the_readme(tmp_path, capsys, breakage):
    run, readme = _run(tmp_path)
    if breakage == "no-markers":
        readme.write_text("# project\n")
    elif breakage == "no-results":
        (run / "results.md").unlink()
    else:
        (run / "results.md").write_text(RESULTS_MD.replace("## Table 1", "## Table one"))
    before = readme.read_text()
    assert readme_table.main([str(run), "--readme", str(readme)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("error: ") and "\n" not in err
    assert readme.read_text() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["README.md", "docs"]  # no temp file left behind


def test_reads_what_the_report_writes(tmp_path):
    """The contract with spartn.experiments.report: its Table 1 lands in the README unchanged."""
    from spartn.experiments.report import markdown_tables
    from spartn.experiments.runner import parse_method

    methods = [parse_method("bc"), parse_method("spartn")]
    table = {"bc": {"heldout-ood": {"mean": 0.58, "se": 0.072, "seeds": []}},
             "spartn": {"heldout-ood": {"mean": 0.447, "se": 0.029, "seeds": []}}}
    config = {"experiment": {"profile": "paper-lite", "seeds": [0, 1, 2]}, "eval": {"trials": 5}}
    run, readme = _run(tmp_path)
    (run / "results.md").write_text(markdown_tables(table, methods, ["heldout-ood"], config, {}))
    readme_table.update_readme(run, readme)
    text = readme.read_text()
    assert "| bc | RGB | 58.0 ± 7.2 |" in text and "| spartn | RGB | 44.7 ± 2.9 |" in text
    assert "over 3 policy seed(s); 5 trials per held-out object" in text


def test_the_readme_has_one_results_block():
    text = (ROOT / "README.md").read_text()
    assert text.count(readme_table.BEGIN) == 1 and text.count(readme_table.END) == 1
    assert text.index(readme_table.BEGIN) < text.index(readme_table.END)
