"""The whole pipeline at a toy scale: every stage runs, writes the report, and a re-run resumes from cache."""

from __future__ import annotations

import json
import os

import pytest

from spartn.experiments import run_experiment

TINY = [
    "collect.episodes=2",
    "collect.image_size=32",  # the pipeline at 96 px spent half its time baking the splat renderer's points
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

    # Held-out DART demos for the action error: collected on other scenes, nothing retrained, the report re-measured.
    held = run_experiment("quick", out, overrides=TINY + ["report.heldout_dart_episodes=1"], quiet=True)
    assert marker.stat().st_mtime_ns == before
    assert held["diagnostics"]["action_error_data"] == "heldout-dart.hdf5"
    assert set(held["diagnostics"]["action_error"]) == {"bc", "spartn", "ha"}
    assert held["diagnostics"]["action_error"] != diag["action_error"]  # other states than dart.hdf5's
    assert "scenes no policy trained on" in (out / "results.md").read_text()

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


def _sha(path) -> str:
    import hashlib
    from pathlib import Path

    p = Path(path)
    files = sorted(p.rglob("*")) if p.is_dir() else [p]
    return hashlib.sha256(b"".join(f.read_bytes() for f in files if f.is_file())).hexdigest()[:12]


def _fake_stages(monkeypatch, calls: list):
    """Replace every heavy stage function with a fast stand-in whose output is a pure function of its inputs
    (files and settings), recording what ran. The runner's own cache keys and markers stay real."""
    import json as _json
    from pathlib import Path

    import spartn.augment
    import spartn.data
    import spartn.eval.rollout
    import spartn.experiments.report
    import spartn.experiments.runner as runner
    import spartn.nerf
    import spartn.policy
    import spartn.sim.collect

    def collect(objects, episodes, seed, out, dart=False, workers=1, image_size=96, quiet=False, expert="deadline",
                close="policy", ray_address=None, resources=None):
        calls.append(("collect", Path(out).name))
        Path(out).parent.mkdir(parents=True, exist_ok=True)
        Path(out).write_text(_json.dumps([objects, episodes, seed, dart, image_size]))
        return Path(out)

    def fit_many(dataset, demos, out, config=None, **kw):
        calls.append(("nerf", "fields"))
        Path(out).mkdir(parents=True, exist_ok=True)
        (Path(out) / "demo_0.field").write_text(_json.dumps([_sha(dataset), getattr(config, "steps", None)]))
        return [Path(out) / "demo_0.field"]

    def augment(dataset, out, params, synth_kwargs=None, **kw):
        calls.append(("augment", params.synthesizer))
        # Only the NeRF synthesizer reads the fields; each reads its own options.
        used = {"nerf": ("renderer",), "homography": ("fill",)}.get(params.synthesizer, ())
        fields = _sha(synth_kwargs["nerf_dir"]) if params.synthesizer == "nerf" else None
        Path(out).parent.mkdir(parents=True, exist_ok=True)
        Path(out).write_text(_json.dumps([_sha(dataset), params.to_attrs(), fields,
                                          [synth_kwargs[k] for k in used]]))
        return {"samples": 1, "clipped_fraction": 0.0}

    def train(cfg):
        calls.append(("train", Path(cfg.out).parent.name))
        Path(cfg.out).mkdir(parents=True, exist_ok=True)
        ckpt = Path(cfg.out) / "checkpoint.pt"
        ckpt.write_text(_json.dumps([_sha(cfg.data), _sha(cfg.aug) if cfg.aug else None, cfg.steps, cfg.batch,
                                     cfg.lr, cfg.seed, cfg.image_aug, cfg.encoder, cfg.loss]))
        return ckpt

    def dagger_job(job):
        job = dict(job)
        unit, key = job.pop("_unit"), job.pop("_key")
        calls.append(("train", "dagger"))
        ckpt = Path(unit) / "checkpoint.pt"
        ckpt.parent.mkdir(parents=True, exist_ok=True)
        ckpt.write_text(_json.dumps([_sha(job["data"]), _sha(job["init_policy"]), job["steps"], job["rounds"]]))
        runner.Cache.mark(unit, key, {"checkpoint": "checkpoint.pt", "rounds": job["rounds"]})
        return str(ckpt)

    def evaluate(policy, objects, trials, seed, out_dir, **kw):
        calls.append(("eval", Path(out_dir).parent.parent.name))
        result = {"success_rate": 0.5, "trials": [{}] * trials}
        Path(out_dir).mkdir(parents=True, exist_ok=True)
        (Path(out_dir) / "results.json").write_text(_json.dumps(result))  # as the real one does: the runner checks
        return result

    def write_report(out, config, methods, seeds, timings, policy_dir, **farm):
        calls.append(("report", "report"))
        return {"methods": {}}

    monkeypatch.setattr(spartn.sim.collect, "collect", collect)
    monkeypatch.setattr(spartn.data, "validate", lambda p: {"demos": 1, "steps": 1, "success_rate": 1.0})
    monkeypatch.setattr(spartn.nerf, "fit_many", fit_many)
    monkeypatch.setattr(spartn.augment, "augment", augment)
    monkeypatch.setattr(spartn.policy, "train", train)
    monkeypatch.setattr(runner, "_dagger_job", dagger_job)
    monkeypatch.setattr(spartn.policy.Policy, "load", classmethod(lambda cls, path, **kw: path))
    monkeypatch.setattr(spartn.eval.rollout, "evaluate", evaluate)
    monkeypatch.setattr(spartn.experiments.report, "write_report", write_report)


def test_a_changed_setting_reruns_exactly_the_stages_downstream_of_it(tmp_path, monkeypatch):
    """nerf → augment → train → eval → report: change one setting of each stage and exactly the units that
    depend on it rerun (regression: a new nerf.steps re-fitted the fields and rebuilt the NeRF set but kept the
    old SPARTN policies, and with them their evaluations)."""
    calls: list = []
    _fake_stages(monkeypatch, calls)
    base = ["collect.dart_episodes=1", "methods.run=['bc','spartn','ha','dagger']", "eval.max_objects=0",
            "experiment.workers=1", "nerf.steps=20"]
    overrides = list(base)

    def rerun(*changes) -> set:
        for c in changes:
            overrides[:] = [o for o in overrides if o.split("=")[0] != c.split("=")[0]] + [c]
        calls.clear()
        run_experiment("quick", tmp_path / "run", overrides=overrides, quiet=True)
        assert calls.count(("report", "report")) == 1  # the report is rebuilt on every run
        return {c for c in calls if c[0] != "report"}

    everything = {("collect", "demos.hdf5"), ("collect", "dart.hdf5"), ("nerf", "fields"), ("augment", "nerf"),
                  ("augment", "homography"), ("train", "bc"), ("train", "spartn"), ("train", "ha"),
                  ("train", "dagger"), ("eval", "bc"), ("eval", "spartn"), ("eval", "ha"), ("eval", "dagger")}
    assert rerun() == everything
    assert rerun() == set()
    assert rerun("eval.trials=2") == {("eval", "bc"), ("eval", "spartn"), ("eval", "ha"), ("eval", "dagger")}
    assert rerun("train.steps=7") == {("train", "bc"), ("train", "spartn"), ("train", "ha"), ("train", "dagger"),
                                      ("eval", "bc"), ("eval", "spartn"), ("eval", "ha"), ("eval", "dagger")}
    assert rerun("augment.n_aug=3") == {("augment", "nerf"), ("augment", "homography"), ("train", "spartn"),
                                        ("train", "ha"), ("eval", "spartn"), ("eval", "ha")}
    assert rerun("augment.renderer='volume'") == {("augment", "nerf"), ("train", "spartn"), ("eval", "spartn")}
    assert rerun("augment.ha_fill='edge'") == {("augment", "homography"), ("train", "ha"), ("eval", "ha")}
    # The regression: the fields change, so the NeRF set, the SPARTN policies and their evaluations do.
    assert rerun("nerf.steps=30") == {("nerf", "fields"), ("augment", "nerf"), ("train", "spartn"),
                                      ("eval", "spartn")}
    assert rerun("collect.episodes=3") == everything
    assert rerun() == set()


def test_an_evaluation_whose_results_the_driver_cannot_see_fails_the_run(tmp_path, monkeypatch):
    """A task on a node without the shared run folder writes results.json there; the report would skip the seed."""
    import spartn.eval.rollout

    calls: list = []
    _fake_stages(monkeypatch, calls)
    monkeypatch.setattr(spartn.eval.rollout, "evaluate",
                        lambda policy, objects, trials, seed, out_dir, **kw: {"success_rate": 0.5, "trials": [{}]})
    with pytest.raises(RuntimeError, match=r"^eval: 1 evaluation\(s\) finished but wrote no results.json here"):
        run_experiment("quick", tmp_path / "run", overrides=["methods.run=['bc']", "experiment.seeds=[0]",
                                                             "eval.sets=['heldout-ood']", "experiment.workers=1"],
                       quiet=True)
    assert ("report", "report") not in calls


def test_other_simulator_code_recollects_and_only_changed_demos_rerun_the_rest(tmp_path, monkeypatch):
    """The collect, DAgger and the evaluations are keyed by the simulator's code (a run never reuses demos or
    rollouts made by other code), every later stage by the demos' bytes too: new code that collects the same bytes
    reruns the collect and the evaluations (the solid table of 262b62e changed no demo and every rollout), new code
    that collects other demos reruns everything."""
    import spartn.sim.collect

    calls: list = []
    _fake_stages(monkeypatch, calls)
    overrides = ["collect.dart_episodes=1", "methods.run=['bc','ha','dagger']", "experiment.workers=1"]

    def rerun() -> set:
        calls.clear()
        run_experiment("quick", tmp_path / "run", overrides=overrides, quiet=True)
        return {c for c in calls if c[0] != "report"}

    collects = {("collect", "demos.hdf5"), ("collect", "dart.hdf5")}
    rollouts = {("train", "dagger"), ("eval", "bc"), ("eval", "ha"), ("eval", "dagger")}
    downstream = {("augment", "homography"), ("train", "bc"), ("train", "ha")} | rollouts
    assert rerun() == collects | downstream
    assert rerun() == set()
    monkeypatch.setattr(spartn.sim.collect, "code_fingerprint", lambda robosuite=False: "other-code")
    # The same bytes: the BC policies stay cached; DAgger's rollouts and every evaluation in the new simulator do not.
    assert rerun() == collects | rollouts
    fake = spartn.sim.collect.collect

    def other_demos(objects, episodes, seed, out, **kw):
        path = fake(objects, episodes, seed, out, **kw)
        path.write_text(path.read_text() + " changed")
        return path

    monkeypatch.setattr(spartn.sim.collect, "collect", other_demos)
    monkeypatch.setattr(spartn.sim.collect, "code_fingerprint", lambda robosuite=False: "third-code")
    assert rerun() == collects | downstream


def test_the_scan_reaches_the_expert_demos_only_and_the_fields_and_reruns_from_collect(tmp_path, monkeypatch):
    """``collect.scan=K`` scans before each expert demo (not the DART ones) and ``nerf.scan`` reaches the fits;
    unset, neither is passed (earlier runs keep their keys)."""
    import spartn.nerf
    import spartn.sim.collect

    calls: list = []
    _fake_stages(monkeypatch, calls)
    seen = {"collect": [], "nerf": []}
    fake_collect, fake_fit = spartn.sim.collect.collect, spartn.nerf.fit_many

    def collect(*a, scan=None, **kw):
        seen["collect"].append((os.path.basename(kw["out"]), scan))
        return fake_collect(*a, **kw)

    def fit_many(*a, scan=None, **kw):
        seen["nerf"].append(scan)
        return fake_fit(*a, **kw)

    monkeypatch.setattr(spartn.sim.collect, "collect", collect)
    monkeypatch.setattr(spartn.nerf, "fit_many", fit_many)
    base = ["collect.dart_episodes=1", "methods.run=['bc','dart','spartn']", "experiment.workers=1"]
    run_experiment("quick", tmp_path / "run", overrides=base, quiet=True)
    assert seen == {"collect": [("demos.hdf5", None), ("dart.hdf5", None)], "nerf": [None]}
    calls.clear()
    seen = {"collect": [], "nerf": []}
    run_experiment("quick", tmp_path / "run", overrides=base + ["collect.scan=5", "nerf.scan=false"], quiet=True)
    assert seen == {"collect": [("demos.hdf5", 5), ("dart.hdf5", None)], "nerf": [False]}
    assert {c[0] for c in calls} >= {"collect", "nerf", "train", "eval"}


def test_dart_seed_gives_dart_the_expert_demos_scenes_and_only_then_recollects(tmp_path, monkeypatch):
    """DART collects with ``collect.seed + 1`` (other objects and start scenes) unless ``collect.dart_seed`` says
    otherwise; ``dart_seed = seed`` collects DART on the expert demos' own scenes, and setting it reruns from
    collect, while a run that never sets it keeps its collect key."""
    import spartn.sim.collect

    calls: list = []
    _fake_stages(monkeypatch, calls)
    seeds, fake_collect = [], spartn.sim.collect.collect

    def collect(objects, episodes, seed, out, **kw):
        seeds.append((os.path.basename(out), seed))
        return fake_collect(objects, episodes, seed, out, **kw)

    monkeypatch.setattr(spartn.sim.collect, "collect", collect)
    base = ["collect.dart_episodes=1", "collect.seed=4", "methods.run=['bc','dart']", "experiment.workers=1"]
    run_experiment("quick", tmp_path / "run", overrides=base, quiet=True)
    assert seeds == [("demos.hdf5", 4), ("dart.hdf5", 5)]
    seeds.clear()
    run_experiment("quick", tmp_path / "run", overrides=base, quiet=True)
    assert seeds == []  # unset: the same key, nothing recollected
    run_experiment("quick", tmp_path / "run", overrides=base + ["collect.dart_seed=4"], quiet=True)
    assert seeds == [("demos.hdf5", 4), ("dart.hdf5", 4)]
    assert ("train", "dart") in calls


def test_heldout_dart_demos_come_from_unseen_scenes_reach_the_report_and_rerun_nothing_else(tmp_path, monkeypatch):
    """``report.heldout_dart_episodes`` collects DART demos one seed past the expert's and DART's collects, in a
    stage of its own: setting it reruns neither the collect nor any policy, and the report measures on that file. A
    seed that a training collect used is refused."""
    import spartn.experiments.report
    import spartn.sim.collect

    calls: list = []
    _fake_stages(monkeypatch, calls)
    seeds, fake_collect = [], spartn.sim.collect.collect
    fake_report, reported = spartn.experiments.report.write_report, []

    def collect(objects, episodes, seed, out, **kw):
        seeds.append((os.path.basename(out), seed, episodes, kw.get("dart")))
        return fake_collect(objects, episodes, seed, out, **kw)

    def write_report(*args, error_data=None, **kw):
        reported.append(error_data)
        return fake_report(*args, **kw)

    monkeypatch.setattr(spartn.sim.collect, "collect", collect)
    monkeypatch.setattr(spartn.experiments.report, "write_report", write_report)
    base = ["collect.dart_episodes=1", "collect.seed=4", "methods.run=['bc','dart']", "experiment.workers=1"]
    run_experiment("quick", tmp_path / "run", overrides=base, quiet=True)
    assert [s[:2] for s in seeds] == [("demos.hdf5", 4), ("dart.hdf5", 5)] and reported == [None]
    seeds.clear(), calls.clear()
    run_experiment("quick", tmp_path / "run", overrides=base + ["report.heldout_dart_episodes=3"], quiet=True)
    assert seeds == [("heldout-dart.hdf5", 6, 3, True)]
    assert reported[-1] == tmp_path / "run" / "heldout" / "heldout-dart.hdf5"
    assert not [c for c in calls if c[0] in ("train", "eval")]
    seeds.clear()
    run_experiment("quick", tmp_path / "run", overrides=base + ["report.heldout_dart_episodes=3"], quiet=True)
    assert seeds == []  # cached
    later = ["collect.dart_seed=9", "report.heldout_dart_episodes=3"]
    run_experiment("quick", tmp_path / "run", overrides=base + later, quiet=True)
    assert ("heldout-dart.hdf5", 10, 3, True) in seeds  # one past the larger training seed
    with pytest.raises(ValueError, match="heldout_dart_seed = 4 is a training collect's seed"):
        run_experiment("quick", tmp_path / "run", overrides=base + ["report.heldout_dart_episodes=3",
                                                                    "report.heldout_dart_seed=4"], quiet=True)


def test_the_close_mode_reaches_collect_and_eval_and_keys_only_runs_that_set_it(tmp_path, monkeypatch):
    """``collect.close=env`` (the quick profile's own) collects both demo files and evaluates every policy under
    the env close, and changing it on a finished run reruns every stage (the keys of runs that never set it are
    pinned by the test below)."""
    import spartn.eval.rollout
    import spartn.sim.collect

    calls: list = []
    _fake_stages(monkeypatch, calls)
    seen = {"collect": [], "eval": []}
    fake_collect, fake_eval = spartn.sim.collect.collect, spartn.eval.rollout.evaluate

    def collect(*a, close="policy", **kw):
        seen["collect"].append(close)
        return fake_collect(*a, **kw)

    def evaluate(*a, close="policy", **kw):
        seen["eval"].append(close)
        return fake_eval(*a, **kw)

    monkeypatch.setattr(spartn.sim.collect, "collect", collect)
    monkeypatch.setattr(spartn.eval.rollout, "evaluate", evaluate)
    base = ["collect.dart_episodes=1", "methods.run=['bc']", "experiment.workers=1"]
    run_experiment("quick", tmp_path / "run", overrides=base + ["collect.close=policy"], quiet=True)
    assert set(seen["collect"]) == {"policy"} and set(seen["eval"]) == {"policy"}
    calls.clear()
    seen = {"collect": [], "eval": []}
    run_experiment("quick", tmp_path / "run", overrides=base, quiet=True)  # the profile's own: env, since e92c2e9
    assert seen["collect"] == ["env", "env"] and seen["eval"] and set(seen["eval"]) == {"env"}
    assert {c[0] for c in calls} >= {"collect", "train", "eval"}


def test_the_dagger_labelling_window_reaches_the_dagger_job_and_reruns_only_dagger(tmp_path, monkeypatch):
    """``--set dagger.label_steps=[6,12]`` and ``--set dagger.warm_start=true`` are passed to DaggerConfig and
    retrain DAgger only; a run that never sets them passes none (its DAgger key and config stay as before)."""
    import spartn.experiments.runner as runner_mod
    from spartn.eval.dagger import DaggerConfig

    calls: list = []
    _fake_stages(monkeypatch, calls)
    fake, windows = runner_mod._dagger_job, []

    def dagger_job(job):
        cfg = DaggerConfig(**{k: v for k, v in job.items() if not k.startswith("_")})
        windows.append(cfg.label_steps if not cfg.warm_start else ("warm", cfg.label_steps))
        return fake(job)

    monkeypatch.setattr(runner_mod, "_dagger_job", dagger_job)
    base = ["collect.dart_episodes=1", "methods.run=['bc','dagger']", "experiment.workers=1"]
    run_experiment("quick", tmp_path / "run", overrides=base, quiet=True)
    assert windows == [None]
    calls.clear()
    run_experiment("quick", tmp_path / "run", overrides=base + ["dagger.label_steps=[6, 12]"], quiet=True)
    assert windows == [None, (6, 12)]
    # (its evaluations follow the checkpoint's bytes, which this fake writes the same)
    assert {c for c in calls if c[0] not in ("report", "eval")} == {("train", "dagger")}
    calls.clear()
    run_experiment("quick", tmp_path / "run", overrides=base + ["dagger.label_steps=[6, 12]",
                                                                "dagger.warm_start=true"], quiet=True)
    assert windows == [None, (6, 12), ("warm", (6, 12))]
    assert {c for c in calls if c[0] not in ("report", "eval")} == {("train", "dagger")}


def test_the_simulator_fingerprint_follows_its_sources(tmp_path, monkeypatch):
    from pathlib import Path

    import spartn.sim.collect as collect_mod

    a = collect_mod.code_fingerprint()
    assert a == collect_mod.code_fingerprint() and len(a) == 16
    real = Path.read_bytes
    monkeypatch.setattr(Path, "read_bytes", lambda self: real(self) + (b"#" if self.name == "robosuite.py" else b""))
    assert collect_mod.code_fingerprint() == a  # the robosuite adapter keys robosuite demos only: caches stay
    monkeypatch.setattr(Path, "read_bytes", lambda self: real(self) + (b"#" if self.name == "expert.py" else b""))
    assert collect_mod.code_fingerprint() != a


def test_devices_key_only_what_they_change_and_the_cpu_keys_as_before(tmp_path, monkeypatch):
    """`nerf.device` decides the fields and what is made from them; `train.device` every policy. The CPU keys like a
    profile written before devices existed, so existing caches stay valid. Every job gets its device."""
    import re

    from spartn.experiments.config import PROFILE_DIR

    calls: list = []
    _fake_stages(monkeypatch, calls)
    import spartn.policy

    seen = []
    fake_train = spartn.policy.train
    monkeypatch.setattr(spartn.policy, "train", lambda cfg: seen.append(cfg.device) or fake_train(cfg))
    base = ["collect.dart_episodes=1", "methods.run=['bc','spartn','ha','dagger']", "eval.max_objects=0",
            "experiment.workers=1", "nerf.steps=20"]
    # A user's copy of the quick profile from before devices existed: no device keys at all.
    old_style = tmp_path / "old.toml"
    old_style.write_text(re.sub(r"\ndevice = [^\n]*", "", (PROFILE_DIR / "quick.toml").read_text()))
    assert "device" not in old_style.read_text()

    def rerun(profile="quick", *changes, **kw) -> set:
        calls.clear()
        run_experiment(profile, tmp_path / "run", overrides=base + list(changes), quiet=True, **kw)
        return {c for c in calls if c[0] != "report"}

    assert len(rerun(str(old_style))) == 13
    assert rerun("quick") == set()  # device = "cpu" keys like no device
    assert rerun(str(old_style), "nerf.device=cpu", "train.device=cpu") == set()
    seen.clear()
    policies = {("train", "bc"), ("train", "spartn"), ("train", "ha"), ("train", "dagger")}
    assert rerun("quick", "train.device=cuda") == policies
    assert seen == ["cuda"] * 3  # the three BC jobs (DAgger's job is faked whole)
    assert rerun("quick", "train.device=cuda") == set()
    spartn = {("nerf", "fields"), ("augment", "nerf"), ("train", "spartn"), ("eval", "spartn")}
    assert rerun("quick", "nerf.device=cuda", "train.device=cuda") == spartn
    # --device sets both; --set after it wins.
    assert rerun("quick", device="cuda") == set()
    assert rerun("quick", "nerf.device=cpu", device="cuda") == spartn
    with pytest.raises(ValueError, match="train.device='gpu': not a torch device"):
        rerun("quick", "train.device=gpu")
    with pytest.raises(ValueError, match=r"no key 'fit' in \[resources\] "
                                         r"\(have collect, nerf, augment, train, dagger, eval, report\)"):
        rerun("quick", "resources.fit={cpus=2}")
    with pytest.raises(ValueError, match=r"resources\.nerf: unknown key\(s\) gpu"):
        rerun("quick", "resources.nerf={gpu=1}")
