"""DAgger (Table 1's online baseline): roll out, relabel with the expert, aggregate into a §3 file, retrain."""

from __future__ import annotations

import json
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from spartn.data import load_demos, validate
from spartn.eval.dagger import DaggerConfig, dagger, episode_plan, relabelled_demo
from spartn.policy import Policy


def test_relabelled_demo_pairs_visited_states_with_expert_labels():
    n = 4
    record = SimpleNamespace(
        images=np.zeros((n, 8, 8, 3), np.uint8),
        T_world_ee=np.tile(np.eye(4), (n, 1, 1)),
        actions=np.zeros((n, 7)),
        expert_actions=np.array([[0.5] * 6 + [-1.0]] * (n - 1) + [[1.5] * 6 + [1.0]]),
        success=False,
    )
    demo = relabelled_demo(record, "demo_7", "obj")
    assert demo.name == "demo_7" and len(demo) == n and demo.success is False
    np.testing.assert_array_equal(demo.actions[0], [0.5] * 6 + [-1.0])
    np.testing.assert_array_equal(demo.actions[-1], [1.0] * 6 + [1.0])  # clipped to [-1, 1]
    assert relabelled_demo(SimpleNamespace(**{**vars(record), "expert_actions": None}), "demo_0") is None


def test_episode_plan_is_seeded_and_differs_per_round():
    a, b, c, d = (np.concatenate(episode_plan(s, r, 20, 899)) for s, r in ((0, 1), (0, 1), (0, 2), (1, 1)))
    assert np.array_equal(a, b) and not np.array_equal(a, c) and not np.array_equal(a, d)
    objects, _ = episode_plan(0, 1, 20, 899)
    assert objects.min() >= 0 and objects.max() < 899 and objects.max() >= 20  # not just the first 20


@pytest.fixture(scope="module")
def sim_demos(tmp_path_factory):
    from spartn.sim.collect import collect
    from spartn.sim.objects import resolve_objects

    out = tmp_path_factory.mktemp("dagger") / "demos.hdf5"
    return collect(resolve_objects("train")[:2], 2, seed=0, out=out, image_size=32, quiet=True)


def test_dagger_tiny_run(tmp_path, sim_demos):
    cfg = DaggerConfig(data=sim_demos, out=tmp_path / "dagger", objects="train", rounds=1, episodes_per_round=2,
                       steps=4, batch=8, seed=0, max_steps=6, label_steps=None, quiet=True)
    summary = dagger(cfg)
    assert [r["round"] for r in summary["rounds"]] == [0, 1]
    agg = tmp_path / "dagger" / "round_1" / "dagger.hdf5"
    assert validate(agg)["demos"] == 2
    demos, meta = load_demos(agg)
    # Every visited state of each rollout is relabelled (≤ max_steps per episode).
    assert summary["rounds"][1]["dagger_samples"] == sum(len(d) for d in demos) <= 2 * 6
    assert all(np.all(np.abs(d.actions) <= 1.0) and d.images.shape[1:] == (32, 32, 3) for d in demos)
    assert all("scene" in d.attrs for d in demos)
    config = json.loads((tmp_path / "dagger" / "round_1" / "config.json").read_text())
    base = json.loads((tmp_path / "dagger" / "round_0" / "config.json").read_text())
    assert config["data"]["original_samples"] == base["data"]["original_samples"] + sum(len(d) for d in demos)
    policy = Policy.load(summary["checkpoint"], threads=None)
    assert policy.act(np.zeros((32, 32, 3), np.uint8), np.eye(4)).shape == (7,)
    assert json.loads((tmp_path / "dagger" / "summary.json").read_text())["checkpoint"] == summary["checkpoint"]
    assert meta.attrs["expert"] == "deadline"  # sim_demos' collector


def test_a_windowed_dagger_relabels_only_its_steps_and_trains_on_their_step_index(tmp_path, sim_demos):
    """``label_steps=(2, 4)``: every aggregated sample is a rollout state at step 2 or 3, stored with that step
    (``rollout_step``), and the file validates."""
    from spartn.policy.data import demo_steps

    cfg = DaggerConfig(data=sim_demos, out=tmp_path / "dagger", objects="train", rounds=1, episodes_per_round=2,
                       steps=2, batch=8, seed=0, max_steps=6, label_steps=(2, 4), quiet=True)
    summary = dagger(cfg)
    agg = tmp_path / "dagger" / "round_1" / "dagger.hdf5"
    assert validate(agg)["demos"] >= 1
    demos, _ = load_demos(agg)
    steps = np.concatenate([demo_steps(d) for d in demos])
    assert set(steps.tolist()) <= {2, 3} and summary["rounds"][1]["dagger_samples"] == len(steps) > 0
    assert json.loads((tmp_path / "dagger" / "progress.json").read_text())["identity"]["label_steps"] == [2, 4]
    assert DaggerConfig(data="x").label_steps == (6, 12)  # GA-DDPG's window, the default
    assert "label_steps" not in DaggerConfig(data="x", label_steps=None).to_dict()  # the old rule keeps its identity
    with pytest.raises(ValueError, match="label_steps"):
        DaggerConfig(data="x", label_steps=(4, 4))


def test_dagger_relabels_with_the_expert_that_collected_the_demos(tmp_path, sim_demos, monkeypatch):
    """The relabelling expert is the demos' own (their ``expert`` attribute) unless the config names one."""
    import shutil

    import h5py

    import spartn.eval.dagger as dagger_mod

    data = tmp_path / "capped.hdf5"
    shutil.copyfile(sim_demos, data)
    with h5py.File(data, "r+") as f:
        f["data"].attrs["expert"] = "capped"
    seen = []

    def fake_relabels(policy, objects, seeds, scene_config=None, start_index=0, max_steps=40, quiet=True,
                      expert="deadline", label_steps=None):
        seen.append(expert)
        return [], []

    monkeypatch.setattr(dagger_mod, "collect_relabels", fake_relabels)
    monkeypatch.setattr(dagger_mod, "write_demos", lambda path, demos, meta, valid_fraction: None)
    monkeypatch.setattr("spartn.policy.train", lambda tc: tmp_path / "ckpt.pt")
    monkeypatch.setattr("spartn.policy.Policy.load", staticmethod(lambda path: None))
    (tmp_path / "ckpt.pt").write_bytes(b"")
    for name, want in ((None, "capped"), ("deadline-sticky", "deadline-sticky")):
        dagger(DaggerConfig(data=data, out=tmp_path / f"d-{name}", rounds=1, episodes_per_round=1, steps=1,
                            expert=name, quiet=True))
        assert seen.pop() == want


@pytest.mark.parametrize("warm", [False, True])
def test_a_warm_started_round_fine_tunes_the_previous_rounds_policy(tmp_path, sim_demos, monkeypatch, warm):
    """With ``warm_start`` round r trains from round r−1's checkpoint (round 1 from the init BC policy); without it
    every round starts from a random initialisation. The option joins the resume identity only when on."""
    import spartn.eval.dagger as dagger_mod

    inits = []

    def fake_train(tc):
        inits.append(None if tc.init is None else Path(tc.init).name)
        ckpt = Path(tc.out) / "checkpoint.pt"
        ckpt.parent.mkdir(parents=True, exist_ok=True)
        ckpt.write_bytes(b"")
        return ckpt

    monkeypatch.setattr(dagger_mod, "collect_relabels", lambda *a, **k: ([], []))
    monkeypatch.setattr(dagger_mod, "write_demos", lambda path, demos, meta, valid_fraction: path)
    monkeypatch.setattr("spartn.policy.train", fake_train)
    monkeypatch.setattr("spartn.policy.Policy.load", staticmethod(lambda path: None))
    (tmp_path / "bc.pt").write_bytes(b"")
    cfg = DaggerConfig(data=sim_demos, out=tmp_path / "d", rounds=2, episodes_per_round=1, steps=1,
                       init_policy=tmp_path / "bc.pt", warm_start=warm, quiet=True)
    summary = dagger(cfg)
    assert [r["round"] for r in summary["rounds"]] == [0, 1, 2]
    assert inits == (["bc.pt", "checkpoint.pt"] if warm else [None, None])
    assert ("warm_start" in cfg.to_dict()) == warm


def test_a_killed_dagger_resumes_after_its_last_finished_round(tmp_path, sim_demos, monkeypatch):
    """A failure in round 2's rollouts keeps round 0 and 1; the rerun does round 2 only, and ends with what an
    uninterrupted run ends with (the same aggregate and the same final weights)."""
    import torch

    import spartn.eval.dagger as dagger_mod

    def cfg(out):
        return DaggerConfig(data=sim_demos, out=tmp_path / out, objects="train", rounds=2, episodes_per_round=1,
                            steps=3, batch=8, seed=0, max_steps=5, label_steps=None, quiet=True)

    whole = dagger(cfg("whole"))
    relabels, calls, fail_at = dagger_mod.collect_relabels, [], [2]

    def dies_in_round_two(*args, **kwargs):
        calls.append(kwargs["start_index"])
        if len(calls) == fail_at[0]:
            raise RuntimeError("killed")
        return relabels(*args, **kwargs)

    monkeypatch.setattr(dagger_mod, "collect_relabels", dies_in_round_two)
    with pytest.raises(RuntimeError, match="killed"):
        dagger(cfg("cut"))
    assert [r["round"] for r in json.loads((tmp_path / "cut" / "progress.json").read_text())["rounds"]] == [0, 1]
    calls.clear()
    fail_at[0] = None
    resumed = dagger(cfg("cut"))
    assert len(calls) == 1  # round 2's rollouts only
    strip = [{k: v for k, v in r.items() if k not in ("checkpoint", "aggregate")} for r in resumed["rounds"]]
    assert strip == [{k: v for k, v in r.items() if k not in ("checkpoint", "aggregate")} for r in whole["rounds"]]
    a = torch.load(whole["checkpoint"], map_location="cpu", weights_only=False)["model"]
    b = torch.load(resumed["checkpoint"], map_location="cpu", weights_only=False)["model"]
    assert a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)
    da, _ = load_demos(tmp_path / "whole" / "round_2" / "dagger.hdf5")
    db, _ = load_demos(tmp_path / "cut" / "round_2" / "dagger.hdf5")
    assert [len(d) for d in da] == [len(d) for d in db]
    assert all(np.array_equal(x.actions, y.actions) and np.array_equal(x.images, y.images)
               for x, y in zip(da, db, strict=True))


@pytest.mark.parametrize("bad", ["6", "6,x", "7,7", "-1,4"])
def test_the_cli_refuses_a_bad_labelling_window_in_one_line(tmp_path, bad):
    from typer.testing import CliRunner

    from spartn.cli import SpartnInputError, app

    data = tmp_path / "demos.hdf5"
    data.write_bytes(b"")
    r = CliRunner().invoke(app, ["dagger", "--data", str(data), "--out", str(tmp_path / "d"), "--label-steps", bad])
    assert isinstance(r.exception, SpartnInputError) and "--label-steps" in str(r.exception)
    assert not (tmp_path / "d").exists()


def test_dagger_trains_with_train_s_recipe_defaults():
    """Every field DaggerConfig shares with TrainConfig has TrainConfig's default, except DAgger's own output
    folder; ``train_config`` hands the recipe on."""
    import dataclasses

    from spartn.policy import TrainConfig

    train = {f.name: f.default for f in dataclasses.fields(TrainConfig)}
    shared = {f.name: f.default for f in dataclasses.fields(DaggerConfig) if f.name in train}
    assert {"steps", "batch", "lr", "ema", "lr_schedule", "grad_clip", "keep", "time_input", "horizon",
            "threads"} <= shared.keys()
    assert {k: v for k, v in shared.items() if v != train[k]} == {"out": "runs/dagger"}
    tc = DaggerConfig(data="x", grad_clip=0.0, keep="last", ema=0.5, lr_schedule="cosine").train_config(
        Path("r"), extra="agg.hdf5")
    assert (tc.grad_clip, tc.keep, tc.ema, tc.lr_schedule, tc.extra, tc.out) == (0.0, "last", 0.5, "cosine",
                                                                                 "agg.hdf5", Path("r"))


@pytest.mark.parametrize("field, value", [("keep", "best"), ("lr_schedule", "step"), ("grad_clip", -1.0),
                                          ("encoder", "vit"), ("rounds", -1), ("episodes_per_round", 0)])
def test_a_bad_recipe_fails_before_any_rollout(field, value):
    with pytest.raises(ValueError, match=field):
        DaggerConfig(data="x", **{field: value})


def test_the_cli_passes_the_recipe_and_refuses_a_bad_one(tmp_path, monkeypatch):
    from typer.testing import CliRunner

    import spartn.eval.dagger as dagger_mod
    from spartn.cli import SpartnInputError, app

    data = tmp_path / "demos.hdf5"
    data.write_bytes(b"")
    seen = []
    monkeypatch.setattr(dagger_mod, "dagger", lambda cfg: seen.append(cfg) or {"rounds": [], "checkpoint": "c"})
    args = ["dagger", "--data", str(data), "--out", str(tmp_path / "d")]
    r = CliRunner().invoke(app, [*args, "--grad-clip", "0", "--keep", "last", "--ema", "0.9", "--lr-schedule",
                                 "cosine", "--warm-start"])
    assert r.exit_code == 0, r.output
    assert (seen[0].grad_clip, seen[0].keep, seen[0].ema, seen[0].lr_schedule) == (0.0, "last", 0.9, "cosine")
    assert seen[0].warm_start
    r = CliRunner().invoke(app, [*args, "--keep", "best"])
    assert isinstance(r.exception, SpartnInputError) and "unknown keep 'best'" in str(r.exception)
    assert len(seen) == 1 and not (tmp_path / "d").exists()
    assert CliRunner().invoke(app, args).exit_code == 0 and not seen[1].warm_start  # from scratch by default


def _resnet18_file(path, seed: int = 7):
    """A ResNet-18 state dict standing in for local ImageNet weights (none can be downloaded here)."""
    import torch
    from torchvision.models import resnet18

    torch.manual_seed(seed)
    net = resnet18(weights=None)
    torch.save(net.state_dict(), path)
    return net


def test_dagger_weights_reach_every_retraining(tmp_path):
    """``spartn dagger --weights FILE`` starts round 0's ResNet-18 from FILE (with a learning rate of 1e-9 its
    trained encoder is still FILE's) and records it in the run's identity, as ``spartn train --weights`` does."""
    import torch
    from typer.testing import CliRunner

    from spartn.cli import app
    from tests.policy.synthetic import write_synthetic

    data = write_synthetic(tmp_path / "demos.hdf5", n_demos=2, steps=6)
    reference = _resnet18_file(tmp_path / "resnet18.pth")
    out = tmp_path / "dg"
    r = CliRunner().invoke(app, ["dagger", "--data", str(data), "--out", str(out), "--rounds", "0", "--steps", "5",
                                 "--batch", "4", "--lr", "1e-9", "--encoder", "resnet18", "--weights",
                                 str(tmp_path / "resnet18.pth"), "--quiet"])
    assert r.exit_code == 0, r.output
    config = json.loads((out / "round_0" / "config.json").read_text())["train"]
    assert config["weights"] == str(tmp_path / "resnet18.pth") and config["encoder"] == "resnet18"
    assert json.loads((out / "progress.json").read_text())["identity"]["weights"] == str(tmp_path / "resnet18.pth")
    trained = Policy.load(out / "checkpoint.pt").model.encoder.net
    torch.testing.assert_close(trained.conv1.weight, reference.conv1.weight, atol=1e-6, rtol=0)
    torch.testing.assert_close(trained.layer4[1].conv2.weight, reference.layer4[1].conv2.weight, atol=1e-6, rtol=0)
    # the freeze-then-train of App. C.1 follows the weights into every retraining
    cfg = DaggerConfig(data=data, encoder="resnet18", steps=10, weights=tmp_path / "resnet18.pth")
    assert cfg.train_config(tmp_path / "round_1", extra="agg.hdf5").freeze_steps == 2


def _bad_weights(tmp_path, kind: str):
    import torch
    from torchvision.models import resnet34

    path = tmp_path / f"{kind}.pth"
    if kind == "garbage":
        path.write_bytes(b"not a torch file")
    elif kind == "empty":
        path.write_bytes(b"")
    elif kind == "other-dict":
        torch.save({"head.weight": torch.zeros(1)}, path)  # a dict of tensors, not a ResNet's
    elif kind == "resnet34":  # holds every ResNet-18 key at its shape, and more
        torch.save(resnet34(weights=None).state_dict(), path)
    return path


@pytest.mark.parametrize("command", ["train", "dagger"])
@pytest.mark.parametrize("kind, message", [("missing", "no such file"),
                                           ("garbage", "not a ResNet-18 state dict (torch.load cannot read it"),
                                           ("empty", "not a ResNet-18 state dict (torch.load cannot read it"),
                                           ("other-dict", "not a ResNet-18 state dict (missing ['conv1.weight'"),
                                           ("resnet34", "not a ResNet-18 state dict (unexpected ['layer1.2."),
                                           ("conv", "--weights is for the resnet18 encoder")])
def test_bad_weights_are_one_line_before_any_output(tmp_path, monkeypatch, capsys, command, kind, message):
    """``train`` and ``dagger`` check ``--weights`` alike, before anything is written: a missing file, one
    ``torch.load`` cannot read, one that is not a ResNet-18 state dict, or weights for the conv encoder each exit
    2 with one line naming the file, and leave no run folder (nor, for DAgger, a rollout)."""
    import spartn.eval.dagger as dagger_mod
    import spartn.policy
    from tests.cli_run import run_main
    from tests.policy.synthetic import write_synthetic

    data = write_synthetic(tmp_path / "demos.hdf5", n_demos=2, steps=6)
    weights = _bad_weights(tmp_path, kind)
    if kind == "conv":  # good weights, wrong encoder
        _resnet18_file(weights)
    started = []
    monkeypatch.setattr(dagger_mod, "dagger", lambda cfg: started.append(cfg))
    monkeypatch.setattr(spartn.policy, "train", lambda cfg: started.append(cfg))
    out = tmp_path / "run"
    code, stdout, stderr = run_main(monkeypatch, capsys, command, "--data", data, "--out", out, "--encoder",
                                    "conv" if kind == "conv" else "resnet18", "--weights", weights, "--quiet")
    assert code == 2 and stdout == "" and not started and not out.exists()
    assert stderr.count("\n") == 1 and stderr.startswith("error: ") and message in stderr, stderr
    assert kind == "conv" or str(weights) in stderr
