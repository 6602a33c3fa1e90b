"""Profiles are plain TOML with validated overrides; method names map onto Table 1's rows."""

from __future__ import annotations

import json

import numpy as np
import pytest

from spartn.experiments import PROFILES, load_profile, parse_method
from spartn.experiments.report import aggregate, markdown_tables
from spartn.experiments.runner import Cache


@pytest.mark.parametrize("name", PROFILES)
def test_bundled_profiles_load_and_name_known_methods(name):
    config = load_profile(name)
    assert config["experiment"]["profile"] == name
    for m in config["methods"]["run"]:
        parse_method(m)
    # GA-DDPG's DART window for its 20-step episodes; a robosuite Lift demo's static part is its ~7 first steps
    assert config["augment"]["window"] == ([0, 13] if name == "robosuite-lite" else [5, 13])
    assert config["augment"]["alpha"] == 0.2 and config["augment"]["beta"] == 0.003


@pytest.mark.parametrize("name", PROFILES)
def test_every_profile_says_whether_the_time_input_is_on(name):
    train = load_profile(name)["train"]
    assert isinstance(train["time_input"], bool) and train["horizon"] == 20
    # paper-lite and its kin run as GA-DDPG does (use_time), as the gate probe did; quick stays RGB only, and so
    # does robosuite-lite (its expert has no deadline)
    assert train["time_input"] is (name not in ("quick", "robosuite-lite"))
    assert load_profile(name, ["train.time_input=true"])["train"]["time_input"] is True


def test_paper_lite_follows_the_protocol():
    """DESIGN §5: Table 1's methods, 4 seeds, >= 100 episodes per held-out set per seed; Table 2's -imgaug rows in
    their own profile."""
    from spartn.experiments.runner import trials_per_object
    from spartn.sim.objects import resolve_objects

    config = load_profile("paper-lite")
    assert {"bc", "ha", "dart", "spartn", "spartn-oracle", "dagger"} <= set(config["methods"]["run"])
    assert len(config["experiment"]["seeds"]) >= 4
    assert set(config["eval"]["sets"]) == {"heldout-id", "heldout-ood"}
    for set_name in config["eval"]["sets"]:
        n = len(resolve_objects(set_name))
        assert n * trials_per_object(config["eval"], n) >= 100
    imgaug = load_profile("paper-lite-imgaug")
    assert {"bc-imgaug", "spartn-imgaug"} <= set(imgaug["methods"]["run"])
    assert imgaug["collect"] == config["collect"] and imgaug["augment"] == config["augment"]
    # GA-DDPG's protocol (docs/sim.md): the environment closes by its depth heuristic, DAgger relabels steps 6-11
    for profile in (config, imgaug, load_profile("paper")):
        assert profile["collect"]["close"] == "depth" and profile["dagger"]["label_steps"] == [6, 12]
        # the Diagnostics' action error on DART demos that neither `dart` nor any other policy trained on
        assert profile["report"]["heldout_dart_episodes"] > 0
    assert load_profile("quick")["collect"]["close"] == "env"
    # Issue 17's default from the measurement: the best fully offline label rule on both benchmarks
    # (docs/runs/pl40l-labels, docs/runs/rs-d8-labels); the paper's Eq. 6 stays one override away
    for name in ("quick", "paper-lite", "paper-lite-imgaug", "paper"):
        assert load_profile(name)["augment"]["label"] == "deadline"
        assert load_profile(name, ["augment.label=paper"])["augment"]["label"] == "paper"


def test_robosuite_lite_follows_the_protocol_on_robosuite_s_lift():
    """Issue 25: BC, DART, both SPARTNs and DAgger, 4 seeds, >= 100 episodes of the task per seed; DART noise and
    DAgger labels where a Lift episode has its motion (it closes near step 7)."""
    from spartn.experiments.runner import trials_per_object
    from spartn.sim.benchmarks import robosuite_task
    from spartn.sim.objects import resolve_objects

    config = load_profile("robosuite-lite")
    assert {"bc", "dart", "spartn", "spartn-oracle", "dagger"} <= set(config["methods"]["run"])
    assert len(config["experiment"]["seeds"]) >= 4
    assert robosuite_task(resolve_objects(config["collect"]["objects"])) == "Lift"
    for set_name in config["eval"]["sets"]:
        objs = resolve_objects(set_name)
        assert robosuite_task(objs) == "Lift" and len(objs) * trials_per_object(config["eval"], len(objs)) >= 100
    assert config["report"]["heldout_dart_episodes"] > 0  # the action error on placements no policy trained on
    assert config["collect"]["close"] == "depth" and config["collect"]["dart_steps"] == [1, 6]  # GA-DDPG's close
    # Issue 17's default from the measurement: the best fully offline label rule on Lift (docs/runs/rs-d8-labels)
    assert config["augment"]["label"] == "deadline"
    assert config["dagger"]["label_steps"] == [0, 40]


def test_overrides_are_parsed_and_checked():
    config = load_profile("quick", ["train.steps=42", "methods.run=['bc']", "collect.objects=heldout-id"])
    assert config["train"]["steps"] == 42
    assert config["methods"]["run"] == ["bc"]
    assert config["collect"]["objects"] == "heldout-id"
    with pytest.raises(ValueError, match="no key 'stepz'"):
        load_profile("quick", ["train.stepz=1"])
    with pytest.raises(ValueError, match="no section"):
        load_profile("quick", ["nope.x=1"])
    # Optional keys: the devices and the per-stage Ray requests, which a profile may leave out.
    config = load_profile("quick", ["resources.nerf={gpus=0.25, cpus=2}", "train.device=cuda"])
    assert config["resources"] == {"nerf": {"gpus": 0.25, "cpus": 2}} and config["train"]["device"] == "cuda"
    with pytest.raises(ValueError, match="no key 'devices' in"):
        load_profile("quick", ["train.devices=cuda"])
    # quick has no [dagger] section nor an episode budget: both are optional keys, so an override may set them
    config = load_profile("quick", ["eval.episodes=100", "dagger.rounds=2", "dagger.episodes_per_round=20",
                                    "collect.dart_steps=[1, 6]"])
    assert config["eval"]["episodes"] == 100 and config["dagger"] == {"rounds": 2, "episodes_per_round": 20}
    assert config["collect"]["dart_steps"] == [1, 6]
    # The training recipe: no profile sets it, so only an override can (issue 16's seed-spread recipe); the label
    # rule is overridden the same way (issue 17's matrix); the runner passes both on.
    config = load_profile("paper-lite", ["train.ema=0.999", "train.lr_schedule=cosine", "augment.label=future"])
    assert (config["train"]["ema"], config["train"]["lr_schedule"]) == (0.999, "cosine")
    assert config["augment"]["label"] == "future"
    from spartn.experiments.runner import _augment_key, _recipe

    assert _recipe(config["train"]) == {"ema": 0.999, "lr_schedule": "cosine", "time_input": True, "horizon": 20,
                                        "grad_clip": 1.0, "keep": "last-stable"}  # TrainConfig's, always passed
    assert _augment_key(config["augment"], "nerf")["label"] == "future"
    config = load_profile("quick", ["train.grad_clip=0", "train.keep=last"])  # the recipe before 2026-12-18
    assert _recipe(config["train"]) == {"grad_clip": 0.0, "keep": "last"}
    with pytest.raises(ValueError, match="unknown profile"):
        load_profile("fast")


def test_method_parsing():
    m = parse_method("spartn-imgaug")
    assert (m.data, m.synthesizer, m.image_aug) == ("demos", "nerf", True)
    assert parse_method("spartn-oracle").synthesizer == "oracle"
    assert parse_method("ha").synthesizer == "homography"
    assert parse_method("dart").data == "dart"
    with pytest.raises(ValueError, match="unknown method"):
        parse_method("gaddpg")


def test_cache_skips_only_matching_settings(tmp_path):
    cache = Cache(tmp_path)
    unit = tmp_path / "stage"
    assert cache.done("train", unit, {"a": 1}) is None
    cache.mark(unit, {"a": 1}, {"checkpoint": "x"})
    assert cache.done("train", unit, {"a": 1})["checkpoint"] == "x"
    assert cache.done("train", unit, {"a": 2}) is None
    assert Cache(tmp_path, force=["train"]).done("train", unit, {"a": 1}) is None
    # A marker written under an older key format still counts when the caller names that format.
    assert cache.done("train", unit, {"a": 2}, legacy={"a": 1})["checkpoint"] == "x"
    assert cache.done("train", unit, {"a": 2}, legacy={"a": 3}) is None


def test_aggregate_mean_and_standard_error(tmp_path):
    methods = [parse_method("bc"), parse_method("spartn")]
    rates = {"bc": [0.2, 0.4, 0.3], "spartn": [0.6, 0.8, 0.7]}
    for name, rs in rates.items():
        for seed, r in enumerate(rs):
            p = tmp_path / "eval" / name / f"seed_{seed}" / "heldout-ood"
            p.mkdir(parents=True)
            trials = [{"object": f"obj{i % 13}", "trial": i // 13, "success": True} for i in range(104)]
            (p / "results.json").write_text(json.dumps({"success_rate": r, "trials": trials}))
    table = aggregate(tmp_path, methods, [0, 1, 2], ["heldout-ood"])
    assert table["spartn"]["heldout-ood"]["mean"] == pytest.approx(0.7)
    assert table["bc"]["heldout-ood"]["se"] == pytest.approx(0.1 / 3**0.5)
    assert table["bc"]["heldout-ood"]["seeds"] == [0.2, 0.4, 0.3]
    md = markdown_tables(table, methods, ["heldout-ood"], load_profile("quick"), {"collect": {"seconds": 3.0}})
    assert "| spartn | RGB | 70.0 ± 5.8 |" in md
    assert "| collect | 3.0 |" in md
    # The heading says what was run, per set (not the profile's trials per object).
    assert table["bc"]["heldout-ood"]["episodes"] == [104] * 3 and table["bc"]["heldout-ood"]["objects"] == [13] * 3
    assert "per policy seed held-out OOD (paper: YCB): 104 episodes (13 objects × 8)," in md


def test_capped_failures_split_failed_episodes_by_kind(tmp_path):
    from spartn.experiments.report import capped_failures, diagnostics_markdown

    trials = [{"success": True, "steps": 12}, {"success": False, "steps": 40}, {"success": False, "steps": 17},
              {"success": False, "steps": 40}]
    for seed in (0, 1):
        p = tmp_path / "eval" / "bc" / f"seed_{seed}" / "heldout-ood"
        p.mkdir(parents=True)
        # Seed 1's file predates "max_steps" in results.json: the benchmark's 40 is assumed.
        body = {"success_rate": 0.25, "trials": trials} | ({"max_steps": 40} if seed == 0 else {})
        (p / "results.json").write_text(json.dumps(body))
    methods = [parse_method("bc"), parse_method("spartn")]
    capped = capped_failures(tmp_path, methods, [0, 1], ["heldout-ood"])
    assert capped == {"bc": {"heldout-ood": pytest.approx(4 / 6)}}
    md = "\n".join(diagnostics_markdown(capped, {}, methods, ["heldout-ood"], "dart.hdf5"))
    assert "| bc | 67 % | — | — | — |" in md and "| spartn | — |" in md


def test_never_closed_splits_failures_where_every_one_is_capped(tmp_path):
    """robosuite does not end an episode at a close, so every failure is capped; the trials' first_close tells the
    failures that never asked to close from those that closed in the wrong place. Sets with a failed trial that
    predates the field get no figure."""
    from spartn.eval.rollout import first_close
    from spartn.experiments.report import never_closed_failures

    assert first_close(np.array([[0] * 6 + [-1.0], [0] * 6 + [0.3], [0] * 6 + [1.0]])) == 1
    assert first_close(np.zeros((3, 7))) is None and first_close(np.zeros((0, 7))) is None
    trials = [{"success": True, "steps": 9, "first_close": 6}, {"success": False, "steps": 40, "first_close": None},
              {"success": False, "steps": 40, "first_close": 12}, {"success": False, "steps": 40, "first_close": None}]
    old = [{"success": False, "steps": 40}]
    for method, set_name, body in (("bc", "robosuite:Lift", trials), ("dart", "robosuite:Lift", trials[:3] + old)):
        for seed in (0, 1):
            p = tmp_path / "eval" / method / f"seed_{seed}" / set_name
            p.mkdir(parents=True)
            (p / "results.json").write_text(json.dumps({"success_rate": 0.25, "max_steps": 40, "trials": body}))
    methods = [parse_method("bc"), parse_method("dart")]
    never = never_closed_failures(tmp_path, methods, [0, 1], ["robosuite:Lift"])
    assert never == {"bc": {"robosuite:Lift": pytest.approx(2 / 3)}}
    from spartn.experiments.report import capped_failures, diagnostics_markdown

    capped = capped_failures(tmp_path, methods, [0, 1], ["robosuite:Lift"])
    md = "\n".join(diagnostics_markdown(capped, {}, methods, ["robosuite:Lift"], "dart.hdf5", never))
    assert "| Method | capped, robosuite:Lift | never closed, robosuite:Lift |" in md
    assert "| bc | 100 % | 67 % | — | — | — |" in md and "| dart | 100 % | — | — | — | — |" in md
    assert "never closed" not in "\n".join(diagnostics_markdown(capped, {}, methods, ["robosuite:Lift"], "x", {}))


def test_pretrained_weights_reach_every_training_job_and_key_it(tmp_path, monkeypatch):
    from spartn.errors import SpartnInputError
    from spartn.eval.dagger import DaggerConfig
    from spartn.experiments.runner import _recipe, _weights_digest

    monkeypatch.chdir(tmp_path)
    (tmp_path / "w.pth").write_bytes(b"weights v1")
    config = load_profile("paper", ["train.weights=w.pth"])
    recipe = _recipe(config["train"])
    # an absolute path: a pool worker or a Ray task opens it from its own working directory
    assert recipe["weights"] == str(tmp_path / "w.pth")
    digest = _weights_digest(recipe)
    (tmp_path / "w.pth").write_bytes(b"weights v2")  # other weights under the same name: another key
    assert _weights_digest(recipe) != digest and set(digest) == {"weights_sha256"}
    # without weights nothing is added, so the keys of runs made before the option stay
    assert "weights" not in _recipe(load_profile("paper")["train"]) and _weights_digest({}) == {}
    with pytest.raises(SpartnInputError, match=r"train.weights 'missing.pth': no such file"):
        _recipe(load_profile("paper", ["train.weights=missing.pth"])["train"])
    with pytest.raises(SpartnInputError, match=r"train.weights is for train.encoder = \"resnet18\".*'conv'"):
        _recipe(load_profile("paper-lite", ["train.weights=w.pth"])["train"])
    # DAgger's retrainings get them too; its resume identity without them is unchanged
    dagger = DaggerConfig(data=tmp_path / "d.hdf5", out=tmp_path / "dg", encoder="resnet18", weights=recipe["weights"])
    assert dagger.train_config(tmp_path / "round_1").weights == recipe["weights"]
    assert dagger.to_dict()["weights"] == recipe["weights"]
    assert "weights" not in DaggerConfig(data=tmp_path / "d.hdf5").to_dict()


def test_a_missing_or_wrong_weights_file_stops_the_experiment_before_any_output(tmp_path):
    from spartn.errors import SpartnInputError
    from spartn.experiments.runner import run_experiment

    with pytest.raises(SpartnInputError, match="no such file"):
        run_experiment("paper", tmp_path / "run", overrides=["train.weights=" + str(tmp_path / "none.pth")])
    assert not (tmp_path / "run").exists()
    # a file that is there but is not a ResNet-18 state dict stops it as early, naming the file
    (tmp_path / "w.pth").write_bytes(b"weights v1")
    with pytest.raises(SpartnInputError, match=r"^train.weights: .*w.pth: not a ResNet-18 state dict \(torch.load"):
        run_experiment("paper", tmp_path / "run", overrides=["train.weights=" + str(tmp_path / "w.pth")])
    assert not (tmp_path / "run").exists()
