"""Table 1's statistics: mean ± SE over seeds, the paired hierarchical-bootstrap CI against BC, the validity gate."""

from __future__ import annotations

import json

import numpy as np
import pytest

from spartn.experiments import load_profile, parse_method
from spartn.experiments.report import markdown_tables, paired_markdown, paired_vs_bc
from spartn.experiments.stats import mean_se, paired_bootstrap, validity_gate


def _exact_rate(rng, n_episodes: int, successes: int) -> np.ndarray:
    """n_episodes outcomes with exactly ``successes`` ones, in random order."""
    return rng.permutation(np.r_[np.ones(successes), np.zeros(n_episodes - successes)])


def test_mean_and_standard_error_over_seeds():
    assert mean_se([0.2, 0.4, 0.3]) == pytest.approx((0.3, 0.1 / np.sqrt(3)))
    assert mean_se([0.5]) == (0.5, 0.0)


def test_degenerate_bootstrap_gives_the_exact_difference_as_both_bounds():
    # Every paired difference is +1 (the method grasps every scene, BC none): every resample's mean is 1.
    r = paired_bootstrap(np.ones((3, 4)), np.zeros((3, 4)))
    assert (r["mean"], r["ci_low"], r["ci_high"], r["bootstrap_se"]) == (1.0, 1.0, 1.0, 0.0)
    # Identical outcomes: a difference of exactly 0, whatever is resampled.
    same = np.array([[1, 0, 1, 1], [0, 0, 1, 0]])
    r = paired_bootstrap(same, same)
    assert (r["mean"], r["ci_low"], r["ci_high"]) == (0.0, 0.0, 0.0)
    assert (r["n_seeds"], r["n_episodes"], r["n_resamples"]) == (2, 4, 10_000)


def _two_stage_bootstrap_se(diff: np.ndarray) -> float:
    """Closed-form SD of the two-stage bootstrap mean: each of the S draws is a seed s (uniform), then the mean of
    E episodes drawn from it, with variance Var_s(m_s) + mean_s(σ_s²) / E (population moments); the grand mean
    averages S such independent draws."""
    S, E = diff.shape
    m, var_within = diff.mean(axis=1), diff.var(axis=1)
    return float(np.sqrt((m.var() + var_within.mean() / E) / S))


def test_known_difference_is_covered_with_the_closed_form_spread():
    # 4 seeds × 100 episodes: the method succeeds on exactly 60 + 2s scenes of seed s, BC on 40 - s, so the
    # true paired difference is 0.2 + 0.03·mean(s) = 0.245 exactly.
    rng = np.random.default_rng(5)
    method = np.stack([_exact_rate(rng, 100, 60 + 2 * s) for s in range(4)])
    bc = np.stack([_exact_rate(rng, 100, 40 - s) for s in range(4)])
    r = paired_bootstrap(method, bc)
    assert r["mean"] == pytest.approx(0.245)
    assert r["ci_low"] < 0.245 < r["ci_high"] and r["ci_low"] > 0
    se = _two_stage_bootstrap_se(method - bc)
    assert r["bootstrap_se"] == pytest.approx(se, rel=0.03)  # 10,000 resamples: SD known to about 1 %
    # The mean of ~400 bounded differences is close to normal: the percentile interval is about mean ± 1.96 SE.
    assert r["ci_low"] == pytest.approx(0.245 - 1.96 * se, abs=0.2 * se)
    assert r["ci_high"] == pytest.approx(0.245 + 1.96 * se, abs=0.2 * se)
    # Fixed generator seed: the same inputs give the same interval; another seed moves it a little.
    assert paired_bootstrap(method, bc) == r
    assert paired_bootstrap(method, bc, seed=1)["bootstrap_se"] != r["bootstrap_se"]


def test_equally_good_methods_give_an_interval_around_zero():
    # Same number of successes per seed, on different scenes: the observed difference is exactly 0.
    rng = np.random.default_rng(7)
    a = np.stack([_exact_rate(rng, 100, k) for k in (30, 55, 45, 70)])
    b = np.stack([_exact_rate(rng, 100, k) for k in (30, 55, 45, 70)])
    r = paired_bootstrap(a, b)
    assert r["mean"] == 0.0
    assert r["ci_low"] < 0.0 < r["ci_high"]
    assert abs(r["ci_low"] + r["ci_high"]) < 0.3 * (r["ci_high"] - r["ci_low"])  # roughly symmetric about 0


def test_between_seed_spread_widens_the_interval():
    # Same pooled episodes, but in one case the gain sits in two seeds only: resampling seeds must see that.
    even = np.stack([np.r_[np.ones(20), np.zeros(80)]] * 4)
    lumpy = np.stack([np.r_[np.ones(40), np.zeros(60)]] * 2 + [np.zeros(100)] * 2)
    zeros = np.zeros((4, 100))
    r_even, r_lumpy = paired_bootstrap(even, zeros), paired_bootstrap(lumpy, zeros)
    assert r_even["mean"] == r_lumpy["mean"] == pytest.approx(0.2)
    assert r_lumpy["ci_high"] - r_lumpy["ci_low"] > 3 * (r_even["ci_high"] - r_even["ci_low"])


def test_bad_shapes_are_rejected():
    with pytest.raises(ValueError, match="one shape"):
        paired_bootstrap(np.ones((2, 3)), np.ones((2, 4)))
    with pytest.raises(ValueError, match="non-empty"):
        paired_bootstrap(np.ones((0, 3)), np.ones((0, 3)))


def _gate_entry(mean, low, high):
    return {"mean": mean, "ci_low": low, "ci_high": high}


def test_validity_gate_per_set():
    paired = {
        "dagger": {"ood": _gate_entry(0.20, 0.05, 0.35), "id": _gate_entry(0.20, -0.01, 0.40)},
        "dart": {"ood": _gate_entry(0.10, 0.02, 0.18), "id": _gate_entry(0.09, 0.01, 0.17)},
    }
    gate = validity_gate(paired, ["ood", "id"])
    assert gate["sets"]["ood"]["pass"] is True
    assert gate["sets"]["ood"]["dagger"]["pass"] and gate["sets"]["ood"]["dart"]["pass"]  # +10 exactly passes
    assert gate["sets"]["id"]["dagger"]["pass"] is False  # CI includes 0
    assert gate["sets"]["id"]["dart"]["pass"] is False  # +9 < +10
    assert gate["pass"] is False
    missing = validity_gate({"dart": paired["dart"]}, ["ood"])
    assert missing["sets"]["ood"]["dagger"] == {"required": 0.15, "mean": None, "ci_low": None, "ci_high": None,
                                                "pass": False}


def _write_eval(root, method, seed, set_name, outcomes, scene_seeds=None):
    p = root / "eval" / method / f"seed_{seed}" / set_name
    p.mkdir(parents=True, exist_ok=True)
    trials = [{"object": f"obj{e % 2}", "trial": e // 2, "seed": (scene_seeds or range(1000, 2000))[e],
               "success": bool(o), "steps": 20} for e, o in enumerate(outcomes)]
    (p / "results.json").write_text(json.dumps({"success_rate": float(np.mean(outcomes)), "trials": trials}))


def test_report_pairs_episodes_by_seed_and_scene(tmp_path):
    bc = {0: [1, 0, 0, 1, 0, 0], 1: [0, 0, 1, 0, 0, 0]}
    dagger = {0: [1, 1, 1, 1, 0, 1], 1: [1, 1, 1, 1, 1, 0]}
    for seed in (0, 1):
        _write_eval(tmp_path, "bc", seed, "heldout-ood", bc[seed])
        _write_eval(tmp_path, "dagger", seed, "heldout-ood", dagger[seed])
        # DART was evaluated on other scenes: it cannot be paired with BC.
        _write_eval(tmp_path, "dart", seed, "heldout-ood", bc[seed], scene_seeds=list(range(5000, 5006)))
    methods = [parse_method(n) for n in ("bc", "dart", "dagger")]
    paired = paired_vs_bc(tmp_path, methods, [0, 1], ["heldout-ood"])
    assert set(paired) == {"dagger"}
    expected = paired_bootstrap(np.array([dagger[0], dagger[1]]), np.array([bc[0], bc[1]]))
    assert paired["dagger"]["heldout-ood"] == expected
    assert expected["mean"] == pytest.approx((5 + 5 - 2 - 1) / 12)
    gate = validity_gate(paired, ["heldout-ood"])
    md = "\n".join(paired_markdown(paired, gate, methods, ["heldout-ood"]))
    assert "| dagger | " + f"{100 * expected['mean']:+.1f} [{100 * expected['ci_low']:+.1f}, " in md
    assert "| dart |" not in md
    assert "Gate: **FAIL**" in md and "dart (≥ +10)" in md and "not run or not paired: fail" in md
    # The whole results.md keeps "mean ± SE" per cell and carries the comparison.
    table = {"bc": {"heldout-ood": {"mean": 0.25, "se": 0.083}}}
    text = markdown_tables(table, methods, ["heldout-ood"], load_profile("quick"), {},
                           comparison=paired_markdown(paired, gate, methods, ["heldout-ood"]))
    assert "| bc | RGB | 25.0 ± 8.3 |" in text and "## Δ vs BC [95 % CI]" in text and "## Validity gate" in text


def test_write_report_puts_the_comparison_and_the_gate_in_results(tmp_path):
    from spartn.experiments.report import write_report

    config = load_profile("quick", ["methods.run=['bc','dart','dagger']", "eval.sets=['heldout-ood']"])
    methods = [parse_method(n) for n in config["methods"]["run"]]
    outcomes = {"bc": [0, 0, 1, 0, 0, 0], "dart": [1, 0, 1, 0, 1, 0], "dagger": [1, 1, 1, 1, 1, 1]}
    for name, o in outcomes.items():
        _write_eval(tmp_path, name, 0, "heldout-ood", o)
    results = write_report(tmp_path, config, methods, [0], {}, policy_dir=lambda m, s: tmp_path / "none")
    cell = results["methods"]["dagger"]["heldout-ood"]
    assert cell["mean"] == 1.0 and cell["vs_bc"]["mean"] == pytest.approx(5 / 6)
    assert "vs_bc" not in results["methods"]["bc"]["heldout-ood"]
    gate = results["gate"]["sets"]["heldout-ood"]
    assert gate["dagger"]["pass"] is True  # +83 points, every resample positive
    # DART gains on 2 of 6 scenes: (4/6)^6 = 8.8 % of resamples draw neither, so the 2.5 % bound is exactly 0.
    assert gate["dart"]["mean"] == pytest.approx(2 / 6) and gate["dart"]["ci_low"] == 0.0
    assert gate["dart"]["pass"] is False and gate["pass"] is False and results["gate"]["pass"] is False
    on_disk = json.loads((tmp_path / "results.json").read_text())
    assert on_disk["gate"] == results["gate"]
    assert "## Validity gate" in (tmp_path / "results.md").read_text()
    # Without DAgger or DART in the run there is no gate to check.
    bc_only = write_report(tmp_path, load_profile("quick"), [parse_method("bc")], [0], {},
                           policy_dir=lambda m, s: tmp_path)
    assert bc_only["gate"] is None
