"""``spartn compare``: rows from method folders of different runs, paired Δ only over the same scenes."""

from __future__ import annotations

import json

import numpy as np
import pytest

from spartn.errors import SpartnInputError
from spartn.experiments.compare import compare, markdown, read_outcomes
from spartn.experiments.stats import paired_bootstrap
from tests.cli_run import run_main


def write_method(folder, flags_by_seed, set_name="heldout-ood", scene_offset=0):
    """A method folder as the runner writes it: seed_<s>/<set>/results.json with one trial per flag."""
    for s, flags in flags_by_seed.items():
        trials = [{"object": f"obj{i % 3}", "trial": i // 3, "seed": 1000 + i + scene_offset,
                   "success": bool(f), "steps": 20} for i, f in enumerate(flags)]
        path = folder / f"seed_{s}" / set_name / "results.json"
        path.parent.mkdir(parents=True)
        # stored in reverse: the reader must pair by scene, not by file order
        path.write_text(json.dumps({"success_rate": float(np.mean(flags)), "trials": trials[::-1]}))
    return folder


def test_rows_and_pair_match_the_bootstrap_on_the_same_scenes(tmp_path):
    rng = np.random.default_rng(0)
    a = {s: rng.random(12) < 0.8 for s in range(3)}
    b = {s: rng.random(12) < 0.4 for s in range(3)}
    rows = {"long": write_method(tmp_path / "run1" / "eval" / "bc", a),
            "short": write_method(tmp_path / "run2" / "eval" / "bc", b)}
    result = compare(rows, pairs=[("long", "short")])["heldout-ood"]
    assert result["rows"]["long"]["seeds"] == {s: pytest.approx(a[s].mean()) for s in range(3)}
    rates = [a[s].mean() for s in range(3)]
    assert result["rows"]["long"]["mean"] == pytest.approx(np.mean(rates))
    assert result["rows"]["long"]["se"] == pytest.approx(np.std(rates, ddof=1) / np.sqrt(3))
    expected = paired_bootstrap(np.stack([a[s] for s in range(3)]), np.stack([b[s] for s in range(3)]))
    got = result["paired"]["long - short"]
    assert got["seeds"] == [0, 1, 2]
    for key in ("mean", "ci_low", "ci_high"):
        assert got[key] == pytest.approx(expected[key])


def test_pair_uses_the_seeds_both_rows_have(tmp_path):
    a = {0: [1, 1, 0], 1: [1, 0, 0], 2: [1, 1, 1]}
    b = {1: [0, 0, 0], 2: [0, 1, 1]}
    rows = {"a": write_method(tmp_path / "a", a), "b": write_method(tmp_path / "b", b)}
    got = compare(rows, pairs=[("a", "b")])["heldout-ood"]["paired"]["a - b"]
    assert got["seeds"] == [1, 2]
    assert got["mean"] == pytest.approx((1 / 3 + 1 / 3) / 2)


def test_other_scenes_are_refused_with_both_files(tmp_path):
    rows = {"a": write_method(tmp_path / "a", {0: [1, 0, 1]}),
            "b": write_method(tmp_path / "b", {0: [1, 1, 1]}, scene_offset=7)}
    with pytest.raises(SpartnInputError, match=r"b/seed_0/heldout-ood/results.json and .*a/seed_0.*different scenes"):
        compare(rows)


def test_sets_are_reported_separately_and_missing_ones_skipped(tmp_path):
    write_method(tmp_path / "a", {0: [1, 1]}, "heldout-id")
    write_method(tmp_path / "a", {0: [0, 1]}, "heldout-ood")
    write_method(tmp_path / "b", {0: [0, 0]}, "heldout-ood")
    result = compare({"a": tmp_path / "a", "b": tmp_path / "b"})
    assert set(result) == {"heldout-id", "heldout-ood"}
    assert list(result["heldout-id"]["rows"]) == ["a"] and result["heldout-id"]["paired"] == {}
    assert result["heldout-ood"]["paired"]["b - a"]["mean"] == pytest.approx(-0.5)
    text = markdown(result)
    assert "## heldout-ood" in text and "| b - a | -50.0 [" in text and "| a | 100.0 ± 0.0 | 0: 100.0 | 2 |" in text


def test_bad_inputs(tmp_path):
    with pytest.raises(SpartnInputError, match="no such folder"):
        read_outcomes(tmp_path / "missing", "heldout-ood")
    write_method(tmp_path / "a", {0: [1]})
    with pytest.raises(SpartnInputError, match="names 'c', which is not a row"):
        compare({"a": tmp_path / "a"}, pairs=[("a", "c")])
    (tmp_path / "empty").mkdir()
    with pytest.raises(SpartnInputError, match="no seed_<s>/<set>/results.json"):
        compare({"e": tmp_path / "empty"})
    bad = tmp_path / "bad" / "seed_0" / "heldout-ood" / "results.json"
    bad.parent.mkdir(parents=True)
    bad.write_text('{"success_rate": 1.0}')
    with pytest.raises(SpartnInputError, match=r"bad/seed_0/heldout-ood/results.json: .*'trials'"):
        compare({"bad": tmp_path / "bad"})


def test_cli_prints_tables_and_writes_json(tmp_path, monkeypatch, capsys):
    write_method(tmp_path / "a", {0: [1, 1, 0], 1: [1, 1, 1]})
    write_method(tmp_path / "b", {0: [0, 1, 0], 1: [0, 1, 1]})
    out = tmp_path / "cmp.json"
    code, stdout, err = run_main(monkeypatch, capsys, "compare", f"a={tmp_path / 'a'}", f"b={tmp_path / 'b'}",
                                 "--pair", "a:b", "--json", out)
    assert code == 0, err
    assert "| a - b | +33.3 [" in stdout
    saved = json.loads(out.read_text())
    assert saved["heldout-ood"]["paired"]["a - b"]["mean"] == pytest.approx(1 / 3)
    code, _, err = run_main(monkeypatch, capsys, "compare", "a", "--json", tmp_path / "x.json")
    assert code == 2 and "is not NAME=FOLDER" in err and not (tmp_path / "x.json").exists()
    code, _, err = run_main(monkeypatch, capsys, "compare", f"a={tmp_path / 'a'}", "--pair", "ab")
    assert code == 2 and "is not A:B" in err
