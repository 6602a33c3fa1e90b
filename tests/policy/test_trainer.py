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
    """With image augmentation on, so the torch RNG (crop offsets, jitter) must be restored as well as the
    sampler's generator, the model and the optimizer."""
    aug = write_synthetic(tmp_path / "aug.hdf5", n_demos=4, steps=6, seed=3, augmented=True)
    full = _weights(train(_config(demos_file, tmp_path / "full", aug=aug, steps=20, image_aug=True)))
    train(_config(demos_file, tmp_path / "part", aug=aug, steps=10, image_aug=True))
    resumed = train(_config(demos_file, tmp_path / "part", aug=aug, steps=20, resume=True, image_aug=True))
    part = _weights(resumed)
    assert torch.load(resumed, weights_only=False)["step"] == 20
    assert all(torch.equal(full[k], part[k]) for k in full)


def test_resume_after_a_kill_between_checkpoints(tmp_path, demos_file, monkeypatch):
    """Killed at step 13 of 20 (checkpoints every 5): --resume restarts from step 10 and ends with the weights of
    an uninterrupted run."""
    import spartn.policy.trainer as trainer

    aug = write_synthetic(tmp_path / "aug.hdf5", n_demos=4, steps=6, seed=3, augmented=True)
    kw = {"aug": aug, "steps": 20, "image_aug": True, "ckpt_every": 5}
    full = _weights(train(_config(demos_file, tmp_path / "full", **kw)))
    real, steps_begun = trainer._set_encoder_frozen, []

    def killed_at_13(model, frozen):  # called once at the start of every step
        steps_begun.append(1)
        if len(steps_begun) == 14:
            raise KeyboardInterrupt("killed")
        real(model, frozen)

    monkeypatch.setattr(trainer, "_set_encoder_frozen", killed_at_13)
    with pytest.raises(KeyboardInterrupt):
        train(_config(demos_file, tmp_path / "part", **kw))
    monkeypatch.setattr(trainer, "_set_encoder_frozen", real)
    assert torch.load(tmp_path / "part" / "checkpoint.pt", weights_only=False)["step"] == 10
    part = _weights(train(_config(demos_file, tmp_path / "part", resume=True, **kw)))
    assert all(torch.equal(full[k], part[k]) for k in full)


def test_logged_aug_fraction_is_what_the_sampler_drew(tmp_path, demos_file):
    """train_log's aug_fraction is the share of D̃ rows in the batches of each logging interval: ~1/2 with --aug
    (paper §3.4), exactly 0 without. A trainer that dropped --aug would log 0."""
    from spartn.policy.data import MixedSampler

    aug = write_synthetic(tmp_path / "aug.hdf5", n_demos=4, steps=30, seed=5, augmented=True)
    train(_config(demos_file, tmp_path / "mixed", aug=aug, steps=40, batch=32, log_every=5))
    log = [json.loads(line) for line in (tmp_path / "mixed" / "train_log.jsonl").read_text().splitlines()]
    # Replay the trainer's sampler (same sets, batch and seed): the logged shares are its draws, interval by interval.
    data = load_training_data(demos_file, aug)
    replay = MixedSampler(data.original, data.augmented, batch=32, seed=0)
    drawn = [float(replay.sample_indices()[0].float().mean()) for _ in range(40)]
    np.testing.assert_allclose([r["aug_fraction"] for r in log], np.mean(np.reshape(drawn, (8, 5)), axis=1),
                               atol=1e-12)
    # 1,280 draws with p = 1/2: standard error 0.014; allow 4.
    assert abs(np.mean([r["aug_fraction"] for r in log]) - 0.5) < 4 * 0.5 / np.sqrt(40 * 32)
    train(_config(demos_file, tmp_path / "plain", steps=10, log_every=5))
    plain = [json.loads(line) for line in (tmp_path / "plain" / "train_log.jsonl").read_text().splitlines()]
    assert [r["aug_fraction"] for r in plain] == [0.0, 0.0]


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
    from torchvision.models import resnet18

    torch.manual_seed(123)
    weights = tmp_path / "resnet18.pth"  # stands in for local ImageNet weights
    torch.save(resnet18(weights=None).state_dict(), weights)
    cfg = _config(demos_file, tmp_path / "frozen", encoder="resnet18", steps=3, freeze_fraction=0.99, batch=4,
                  weights=weights)
    assert cfg.freeze_steps == 3
    torch.manual_seed(cfg.seed)
    init = build_policy(cfg, (32, 32)).state_dict()
    frozen = _weights(train(cfg))
    enc = [k for k in init if k.startswith("encoder.")]
    head = [k for k in init if k.startswith(("trunk.", "pose_head."))]
    assert all(torch.equal(init[k], frozen[k]) for k in enc)  # batch-norm statistics included
    assert not all(torch.equal(init[k], frozen[k]) for k in head)
    trained = _weights(train(_config(demos_file, tmp_path / "free", encoder="resnet18", steps=3,
                                     freeze_fraction=0.0, batch=4, weights=weights)))
    assert not all(torch.equal(init[k], trained[k]) for k in enc)


def test_resnet18_from_scratch_is_never_frozen(tmp_path, demos_file):
    """Freeze-then-train protects pretrained features; a random encoder frozen for 20 % of the steps only idles."""
    cfg = _config(demos_file, tmp_path / "scratch", encoder="resnet18", steps=3, freeze_fraction=0.99, batch=4)
    assert cfg.freeze_steps == 0
    torch.manual_seed(cfg.seed)
    init = build_policy(cfg, (32, 32)).state_dict()
    trained = _weights(train(cfg))
    enc = [k for k in init if k.startswith("encoder.") and init[k].is_floating_point()]
    assert not any(torch.equal(init[k], trained[k]) for k in enc if k.endswith("conv1.weight"))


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


def test_batched_image_augmentation_is_torchvision_per_sample():
    """The batched crop + jitter gives, sample by sample, what torchvision's functional ops give with the same
    draws: edge-pad 4 and crop at the drawn offset, then brightness, contrast and saturation in the drawn order.
    The CPU's slices of 16 give the numbers of one pass over the whole batch."""
    from torchvision.transforms.v2 import functional as TF

    from spartn.policy.trainer import ImageAugment

    torch.manual_seed(0)
    x = torch.rand(20, 3, 12, 10)
    aug = ImageAugment((12, 10), pad=2)
    u = aug.draw(len(x))
    got = aug(x, u)
    ops = (TF.adjust_brightness, TF.adjust_contrast, TF.adjust_saturation)
    for i in range(len(x)):
        top, left = (int(v) for v in (u[i, :2] * 5).long().clamp(max=4))
        img = TF.crop(TF.pad(x[i], [2], padding_mode="edge"), top, left, 12, 10)
        factors = 1.0 + (2.0 * u[i, 2:5] - 1.0) * 0.2
        for op in u[i, 5:8].argsort().tolist():
            img = ops[op](img, float(factors[op]))
        torch.testing.assert_close(got[i], img, atol=1e-6, rtol=0)
    assert torch.equal(got, aug._augment(x, u.to(x.dtype)))  # slices of 16 = one pass
    # Every offset and every order is reachable, and the draws differ per sample.
    offsets = (aug.draw(4000)[:, :2] * 5).long().clamp(max=4)
    assert set(offsets.flatten().tolist()) == set(range(5))
    assert len({tuple(r) for r in aug.draw(4000)[:, 5:8].argsort(dim=1).tolist()}) == 6


def test_a_training_step_reads_no_tensor_back(tmp_path, demos_file, monkeypatch):
    """No host sync per step: spartn's own code reads tensor values (item, float, tolist, bool) only at log
    records, validations and checkpoints, so 10 or 40 steps between them cost the same number of reads."""
    import sys

    reads = []

    def counting(name):
        real = getattr(torch.Tensor, name)

        def wrapper(self, *a, **kw):
            caller = sys._getframe(1).f_code.co_filename
            if "/spartn/" in caller and "/tests/" not in caller:
                reads.append((name, caller))
            return real(self, *a, **kw)

        return wrapper

    for name in ("item", "__float__", "tolist", "__bool__"):
        monkeypatch.setattr(torch.Tensor, name, counting(name))
    aug = write_synthetic(tmp_path / "aug.hdf5", n_demos=4, steps=6, seed=3, augmented=True)
    counts = []
    for steps in (10, 40):
        reads.clear()
        train(_config(demos_file, tmp_path / f"run{steps}", aug=aug, steps=steps, log_every=steps, eval_every=steps,
                      ckpt_every=steps, image_aug=True))
        counts.append(len([r for r in reads if "sampler" not in r[1] and "/data.py" not in r[1]]))
    assert counts[0] == counts[1], counts


def test_a_non_finite_loss_stops_training_at_the_next_record_without_a_checkpoint(tmp_path, demos_file, monkeypatch):
    """Losses are read at log records only (no per-step sync), so a NaN at step 7 is reported at the record of step
    10, naming the interval, and no checkpoint is written after it: the one on disk is step 5's."""
    import spartn.policy.trainer as trainer

    real, calls = trainer.bc_loss, []

    def nan_from_step_7(*a, **kw):
        calls.append(1)
        loss, parts = real(*a, **kw)
        return (loss * float("nan"), parts) if len(calls) >= 7 else (loss, parts)

    monkeypatch.setattr(trainer, "bc_loss", nan_from_step_7)
    with pytest.raises(FloatingPointError, match=r"^BC loss became nan between steps 5 and 10$"):
        train(_config(demos_file, tmp_path / "run", steps=20, log_every=5, ckpt_every=5, eval_every=100))
    assert torch.load(tmp_path / "run" / "checkpoint.pt", weights_only=False)["step"] == 5


def test_init_starts_from_a_checkpoints_weights_with_a_fresh_optimizer(tmp_path, demos_file):
    """``init`` (DAgger's warm start): one step at a negligible learning rate leaves the parameters where the init
    checkpoint's kept weights were, far from a random initialisation's; the run starts at step 0."""
    trained = train(_config(demos_file, tmp_path / "a", steps=60))
    a = _weights(trained)
    warm = train(_config(demos_file, tmp_path / "b", steps=1, lr=1e-12, init=trained, keep="last"))
    cold = train(_config(demos_file, tmp_path / "c", steps=1, lr=1e-12, keep="last"))
    params = [name for name, _ in build_policy(_config(demos_file, tmp_path), (32, 32)).named_parameters()]
    b, c = _weights(warm), _weights(cold)
    assert all(torch.allclose(a[k], b[k], atol=1e-6) for k in params)
    assert not all(torch.allclose(a[k], c[k], atol=1e-3) for k in params)
    saved = torch.load(warm, weights_only=False)
    assert saved["step"] == 1 and saved["train_config"]["init"] == str(trained)
    # a resume is of the run it came from: the same init, not another or none
    with pytest.raises(ValueError, match="checkpoint has init="):
        train(_config(demos_file, tmp_path / "b", steps=2, lr=1e-12, keep="last", resume=True))


def test_init_refuses_a_checkpoint_of_another_architecture(tmp_path, demos_file):
    from spartn.policy.inference import CheckpointError

    other = train(_config(demos_file, tmp_path / "a", steps=2, conv_fc=(32, 16)))
    with pytest.raises(CheckpointError, match=r"init: policy_config\.conv_fc"):
        train(_config(demos_file, tmp_path / "b", steps=2, init=other))
    (tmp_path / "junk.pt").write_bytes(b"not a checkpoint")
    with pytest.raises(CheckpointError, match="junk.pt: init: not a readable checkpoint"):
        train(_config(demos_file, tmp_path / "c", steps=2, init=tmp_path / "junk.pt"))
