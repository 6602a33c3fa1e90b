"""The BC trainer: it overfits, is deterministic, resumes exactly, freezes ResNet-18 first, writes its outputs."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from spartn.policy import Policy, TrainConfig, train
from spartn.policy.data import load_training_data
from spartn.policy.trainer import build_policy, validation_loss, validation_losses
from tests.policy.synthetic import SMALL_NET, synthetic_demos, write_synthetic


def _config(data, out, **kw) -> TrainConfig:
    base = {"steps": 20, "batch": 16, "lr": 1e-3, "seed": 0, "quiet": True, "log_every": 5, "eval_every": 10}
    return TrainConfig(data=data, out=out, **{**base, **SMALL_NET, **kw})


def _weights(ckpt) -> dict[str, torch.Tensor]:
    return torch.load(ckpt, weights_only=False)["model"]


def test_overfits_a_small_dataset(tmp_path, demos_file):
    cfg = _config(demos_file, tmp_path / "run", steps=400, log_every=50, eval_every=100)
    ckpt = train(cfg)
    log = [json.loads(line) for line in (tmp_path / "run" / "train_log.jsonl").read_text().splitlines()]
    # Initial loss ≈ MSE 0.16 + BCE 0.69; the stripes determine the action, so it must fall near zero.
    assert log[0]["loss"] > 0.2
    assert log[-1]["loss"] < 0.05
    data = load_training_data(demos_file)
    scale = torch.as_tensor(data.action_scale, dtype=torch.float32)
    assert validation_loss(Policy.load(ckpt, threads=None).model, data.original, scale, cfg, "cpu") < 0.02


def test_point_matching_trainer_reduces_loss(tmp_path, demos_file):
    cfg = _config(demos_file, tmp_path / "run", loss="point-matching", steps=400, log_every=50)
    torch.manual_seed(cfg.seed)
    initial = build_policy(cfg, (32, 32))
    trained = Policy.load(train(cfg), threads=None).model
    data = load_training_data(demos_file)
    scale = torch.as_tensor(data.action_scale, dtype=torch.float32)
    before, after = (validation_losses(m, data.original, scale, cfg, "cpu")["pose"] for m in (initial, trained))
    # L1 point matching converges more slowly than MSE, but must at least halve the control-point error.
    assert after < 0.5 * before


def test_same_seed_same_weights(tmp_path, demos_file):
    a = _weights(train(_config(demos_file, tmp_path / "a", image_aug=True)))
    b = _weights(train(_config(demos_file, tmp_path / "b", image_aug=True)))
    c = _weights(train(_config(demos_file, tmp_path / "c", image_aug=True, seed=1)))
    assert all(torch.equal(a[k], b[k]) for k in a)
    assert not all(torch.equal(a[k], c[k]) for k in a)


def test_resume_continues_exactly(tmp_path, demos_file):
    aug = write_synthetic(tmp_path / "aug.hdf5", n_demos=4, steps=6, seed=3, augmented=True)
    full = _weights(train(_config(demos_file, tmp_path / "full", aug=aug, steps=20)))
    train(_config(demos_file, tmp_path / "part", aug=aug, steps=10))
    resumed = train(_config(demos_file, tmp_path / "part", aug=aug, steps=20, resume=True))
    part = _weights(resumed)
    assert torch.load(resumed, weights_only=False)["step"] == 20
    assert all(torch.equal(full[k], part[k]) for k in full)


def test_resume_refuses_a_different_run(tmp_path, demos_file):
    train(_config(demos_file, tmp_path / "run", steps=5))
    with pytest.raises(ValueError, match="loss"):
        train(_config(demos_file, tmp_path / "run", steps=10, loss="point-matching", resume=True))


def test_outputs_and_checkpoint_contents(tmp_path, demos_file):
    ckpt = train(_config(demos_file, tmp_path / "run", steps=12, ckpt_every=5))
    run = tmp_path / "run"
    assert (run / "loss_curve.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    config = json.loads((run / "config.json").read_text())
    assert config["train"]["steps"] == 12 and config["policy"]["encoder"] == "conv"
    state = torch.load(ckpt, weights_only=False)
    assert state["step"] == 12 and state["image_size"] == [32, 32]
    np.testing.assert_allclose(state["action_scale"], load_training_data(demos_file).action_scale)
    assert {"model", "optimizer", "policy_config", "train_config", "sampler", "torch_rng"} <= set(state)
    valid = [r for r in state["log"] if r.get("valid_loss") is not None]
    assert [r["step"] for r in valid] == [10, 12]


def test_resnet18_encoder_frozen_then_trained(tmp_path, demos_file):
    cfg = _config(demos_file, tmp_path / "frozen", encoder="resnet18", steps=3, freeze_fraction=0.99, batch=4)
    torch.manual_seed(cfg.seed)
    init = build_policy(cfg, (32, 32)).state_dict()
    frozen = _weights(train(cfg))
    enc = [k for k in init if k.startswith("encoder.")]
    head = [k for k in init if k.startswith(("trunk.", "pose_head."))]
    assert all(torch.equal(init[k], frozen[k]) for k in enc)  # batch-norm statistics included
    assert not all(torch.equal(init[k], frozen[k]) for k in head)
    trained = _weights(train(_config(demos_file, tmp_path / "free", encoder="resnet18", steps=3,
                                     freeze_fraction=0.0, batch=4)))
    assert not all(torch.equal(init[k], trained[k]) for k in enc)


def test_bad_config_is_rejected(demos_file):
    with pytest.raises(ValueError, match="encoder"):
        TrainConfig(data=demos_file, encoder="vit")
    with pytest.raises(ValueError, match="loss"):
        TrainConfig(data=demos_file, loss="l2")


def test_extra_demos_in_memory_or_from_a_file(tmp_path, demos_file):
    extra_file = write_synthetic(tmp_path / "extra.hdf5", n_demos=2, steps=5, seed=6, valid_fraction=0.0)
    train(_config(demos_file, tmp_path / "f", steps=2, extra=extra_file))
    train(_config(demos_file, tmp_path / "m", steps=2), extra=synthetic_demos(3, 4, seed=1))
    counts = [json.loads((tmp_path / r / "config.json").read_text())["data"]["original_samples"] for r in "fm"]
    assert counts == [24 + 10, 24 + 12]
