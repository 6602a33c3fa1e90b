"""The whole pipeline at a toy scale: every stage runs, writes the report, and a re-run resumes from cache."""

from __future__ import annotations

import json

from spartn.experiments import run_experiment

TINY = [
    "collect.episodes=2",
    "collect.dart_episodes=1",
    "nerf.steps=20",
    "augment.n_aug=2",
    "train.steps=10",
    "train.batch=8",
    "methods.run=['bc','spartn','ha']",
    "eval.trials=1",
    "eval.max_objects=1",
    "eval.videos=1",
    "experiment.workers=1",
]


def test_quick_pipeline_end_to_end_and_resume(tmp_path):
    out = tmp_path / "run"
    results = run_experiment("quick", out, overrides=TINY, quiet=True)
    assert set(results["methods"]) == {"bc", "spartn", "ha"}
    for cell in results["methods"].values():
        rate = cell["heldout-ood"]
        assert 0.0 <= rate["mean"] <= 1.0 and len(rate["seeds"]) == 1
    assert (out / "results.md").read_text().count("| RGB |") == 3
    assert json.loads((out / "results.json").read_text())["methods"] == results["methods"]
    # Diagnostics: failure kinds and the offline action error of every policy, on DART's demos when collected.
    diag = results["diagnostics"]
    assert diag["action_error_data"] == "dart.hdf5"  # collected for the diagnostics though no method trains on it
    assert set(diag["action_error"]) == {"bc", "spartn", "ha"}
    assert all(e["frames"] > 0 and e["rotation_error_rad"] > 0 for e in diag["action_error"].values())
    assert all(0.0 <= f <= 1.0 for cells in diag["capped_failure_fraction"].values() for f in cells.values())
    assert "## Diagnostics" in (out / "results.md").read_text()
    assert (out / "eval" / "bc" / "seed_0" / "action_error.json").exists()
    for name in ("success.png", "augmented_views.png"):
        assert (out / "report" / name).stat().st_size > 1000
    assert list((out / "report" / "videos").glob("*.mp4"))
    for synth in ("nerf", "homography"):
        assert (out / "augment" / synth / f"aug_{synth}.hdf5").exists()
    timings = json.loads((out / "timings.json").read_text())
    assert {"collect", "nerf", "augment", "train", "eval", "report"} <= set(timings)

    # Resume: nothing is redone, and the numbers are the same.
    marker = out / "policies" / "bc" / "seed_0" / "done.json"
    before = marker.stat().st_mtime_ns
    again = run_experiment("quick", out, overrides=TINY, quiet=True)
    assert again["methods"] == results["methods"]
    assert marker.stat().st_mtime_ns == before
    assert json.loads((out / "timings.json").read_text())["train"] == timings["train"]

    # A run killed mid-stage keeps every unit that finished: policies are marked done one by one.
    import pytest

    import spartn.policy

    real_train = spartn.policy.train
    changed = [o for o in TINY if not o.startswith("train.steps")] + ["train.steps=11"]

    def train_until_ha(cfg):
        if "/ha/" in str(cfg.out):
            raise KeyboardInterrupt("killed")
        return real_train(cfg)

    spartn.policy.train = train_until_ha
    (out / "timings.json").unlink()
    try:
        with pytest.raises(KeyboardInterrupt):
            run_experiment("quick", out, overrides=changed, quiet=True)
    finally:
        spartn.policy.train = real_train
    # Stage times are written as each stage ends, so the killed run kept those of the stages it finished.
    kept = json.loads((out / "timings.json").read_text())
    assert {"collect", "nerf", "augment"} <= set(kept) and "train" not in kept
    after_kill = marker.stat().st_mtime_ns
    assert after_kill != before  # retrained for the new step count, and marked before the kill
    run_experiment("quick", out, overrides=changed, quiet=True)
    assert marker.stat().st_mtime_ns == after_kill
    assert (out / "policies" / "ha" / "seed_0" / "done.json").exists()

    # A moved run folder resumes from its caches: no key or marker holds an absolute path.
    moved = tmp_path / "moved" / "run"
    moved.parent.mkdir()
    out.rename(moved)
    markers = sorted(moved.rglob("done.json"))
    stamps = [p.stat().st_mtime_ns for p in markers]
    final = json.loads((moved / "results.json").read_text())["methods"]
    again = run_experiment("quick", moved, overrides=changed, quiet=True)
    assert again["methods"] == final
    assert [p.stat().st_mtime_ns for p in markers] == stamps
    assert sorted(moved.rglob("done.json")) == markers


def test_augment_cache_key_follows_the_pivot_only_where_it_matters():
    from spartn.experiments.runner import _augment_key

    base = {"n_aug": 4, "alpha": 0.2, "beta": 0.003, "window": [5, 13], "seed": 0}
    hand = {**base, "pivot": "hand"}
    # HA always turns about the camera centre: the pivot must not invalidate its set or its policies.
    assert _augment_key(hand, "homography") == _augment_key(base, "homography") == base
    assert _augment_key(hand, "oracle") != _augment_key(base, "oracle")
    # The default pivot keys like a profile written before the option existed.
    assert _augment_key({**base, "pivot": "ee"}, "nerf") == base
    # The renderer decides only the NeRF set.
    splat = {**base, "renderer": "splat"}
    assert _augment_key(splat, "oracle") == base and _augment_key(splat, "nerf") == splat
    edge = {**base, "ha_fill": "edge"}
    assert _augment_key(edge, "homography") == edge and _augment_key(edge, "nerf") == base
    assert _augment_key({**base, "ha_fill": "black"}, "homography") == base
