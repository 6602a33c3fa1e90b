"""The training recipe that cuts seed spread (issue 16): EMA weights, a cosine learning-rate decay, the gradient
clip and the best-valid weights."""

from __future__ import annotations

import pytest
import torch

from spartn.policy import TrainConfig, train
from spartn.policy.trainer import _batch_loss as _REAL_BATCH_LOSS
from tests.policy.synthetic import SMALL_NET


def _config(data, out, **kw) -> TrainConfig:
    base = {"steps": 6, "batch": 16, "lr": 1e-3, "seed": 0, "quiet": True, "log_every": 2, "eval_every": 2}
    return TrainConfig(data=data, out=out, **{**base, **SMALL_NET, **kw})


def _ckpt(path) -> dict:
    return torch.load(path, weights_only=False)


def test_ema_is_the_exponential_average_of_the_raw_weights(tmp_path, demos_file):
    """EMA starts at the first step's weights, then ema ← d·ema + (1 − d)·w (torch's swa_utils), buffers too."""
    d = 0.7
    one = _ckpt(train(_config(demos_file, tmp_path / "one", steps=1, ema=d)))
    two = _ckpt(train(_config(demos_file, tmp_path / "two", steps=2, ema=d)))
    w1, w2 = one["raw_model"], two["raw_model"]
    for k, v in two["model"].items():
        if v.dtype.is_floating_point:
            torch.testing.assert_close(one["model"][k], w1[k])  # after one step the average is that step's weights
            torch.testing.assert_close(v, d * w1[k] + (1 - d) * w2[k], rtol=1e-5, atol=1e-6)
    assert any(not torch.equal(two["model"][k], w2[k]) for k in w2 if w2[k].dtype.is_floating_point)


def _train_killed_after_first_checkpoint(cfg, monkeypatch) -> dict:
    """Run ``cfg`` and 'kill' it right after its first checkpoint is written; returns that checkpoint."""
    import spartn.policy.trainer as trainer

    real = trainer._atomic_save

    def save_then_die(obj, path):
        real(obj, path)
        raise KeyboardInterrupt

    monkeypatch.setattr(trainer, "_atomic_save", save_then_die)
    with pytest.raises(KeyboardInterrupt):
        train(cfg)
    monkeypatch.setattr(trainer, "_atomic_save", real)
    return _ckpt(cfg.out / "checkpoint.pt")


def test_cosine_schedule_decays_to_zero_and_constant_does_not(tmp_path, demos_file, monkeypatch):
    cos = _ckpt(train(_config(demos_file, tmp_path / "cos", lr_schedule="cosine")))
    const = _ckpt(train(_config(demos_file, tmp_path / "const")))
    assert cos["optimizer"]["param_groups"][0]["lr"] == pytest.approx(0.0, abs=1e-12)
    assert const["optimizer"]["param_groups"][0]["lr"] == pytest.approx(1e-3)
    # after 3 of 6 steps the rate is lr · (1 + cos(π · 3/6)) / 2 = lr / 2
    half = _train_killed_after_first_checkpoint(
        _config(demos_file, tmp_path / "half", lr_schedule="cosine", ckpt_every=3), monkeypatch)
    assert half["step"] == 3
    assert half["optimizer"]["param_groups"][0]["lr"] == pytest.approx(5e-4)


def test_resume_with_ema_and_cosine_after_a_kill_is_exact(tmp_path, demos_file, monkeypatch):
    kw = {"ema": 0.9, "lr_schedule": "cosine", "ckpt_every": 3, "image_aug": True}
    full = _ckpt(train(_config(demos_file, tmp_path / "full", **kw)))
    _train_killed_after_first_checkpoint(_config(demos_file, tmp_path / "part", **kw), monkeypatch)
    resumed = _ckpt(train(_config(demos_file, tmp_path / "part", resume=True, **kw)))
    for k in full["model"]:
        assert torch.equal(full["model"][k], resumed["model"][k]), k
    assert resumed["step"] == 6


def test_recipe_options_are_checked():
    with pytest.raises(ValueError, match="lr_schedule"):
        TrainConfig(data="x", lr_schedule="linear")
    with pytest.raises(ValueError, match="ema"):
        TrainConfig(data="x", ema=1.0)


def test_grad_clip_bounds_every_steps_gradient_norm(tmp_path, demos_file, monkeypatch):
    """The gradient the optimiser steps on has a global norm <= grad_clip; with 0 it is the raw gradient."""
    norms: list[float] = []
    real_step = torch.optim.Adam.step

    def recording_step(self, *a, **kw):
        grads = [p.grad for group in self.param_groups for p in group["params"] if p.grad is not None]
        norms.append(float(torch.linalg.vector_norm(torch.stack([torch.linalg.vector_norm(g) for g in grads]))))
        return real_step(self, *a, **kw)

    monkeypatch.setattr(torch.optim.Adam, "step", recording_step)
    train(_config(demos_file, tmp_path / "raw", grad_clip=0.0))
    raw, norms[:] = list(norms), []
    clip = 0.5 * min(raw)
    train(_config(demos_file, tmp_path / "clipped", grad_clip=clip))
    assert len(norms) == len(raw) == 6
    assert all(n <= clip * (1 + 1e-4) for n in norms)
    assert norms[0] == pytest.approx(clip, rel=1e-4)  # the first step's gradient is the raw one, scaled down


def test_best_valid_keeps_the_weights_of_the_lowest_validation_loss(tmp_path, demos_file, monkeypatch):
    """keep="best-valid": the policy is the weights at the validation check with the lowest loss (here the one
    at step 4 of 6, the losses scripted), which are step 4's of the same run; keep="last" is the final step's."""
    import spartn.policy.trainer as trainer

    real = trainer.validation_losses
    script = iter([0.5, 0.1, 0.3])  # the checks at steps 2, 4 and 6

    def scripted(*a, **kw):
        out = real(*a, **kw)
        return {**out, "loss": next(script)}

    monkeypatch.setattr(trainer, "validation_losses", scripted)
    best = _ckpt(train(_config(demos_file, tmp_path / "best", keep="best-valid")))
    monkeypatch.setattr(trainer, "validation_losses", real)
    four = _ckpt(train(_config(demos_file, tmp_path / "four", steps=4, keep="last")))
    last = _ckpt(train(_config(demos_file, tmp_path / "last", keep="last")))
    assert best["kept_step"] == 4 and last["kept_step"] == 6 and best["step"] == 6
    for k in best["model"]:
        assert torch.equal(best["model"][k], four["model"][k]), k
        assert torch.equal(best["raw_model"][k], last["model"][k]), k  # training went on from the last weights
    assert any(not torch.equal(best["model"][k], last["model"][k]) for k in last["model"])


def test_keep_and_grad_clip_are_checked():
    with pytest.raises(ValueError, match="keep"):
        TrainConfig(data="x", keep="first")
    with pytest.raises(ValueError, match="grad_clip"):
        TrainConfig(data="x", grad_clip=-1.0)


def test_resume_keeps_the_best_weights_found_before_the_kill(tmp_path, demos_file, monkeypatch):
    """The best-valid weights of a check before a kill survive --resume: the lowest loss here is step 2's, the run
    dies after its step-3 checkpoint, and the resumed run's later checks (4, 6) are worse, so step 2's weights stay
    the policy, bit for bit those of an uninterrupted run."""
    import spartn.policy.trainer as trainer

    real = trainer.validation_losses

    def scripted(losses):
        it = iter(losses)
        return lambda *a, **kw: {**real(*a, **kw), "loss": next(it)}

    kw = {"ckpt_every": 3, "keep": "best-valid"}
    monkeypatch.setattr(trainer, "validation_losses", scripted([0.1, 0.4, 0.3]))
    full = _ckpt(train(_config(demos_file, tmp_path / "full", **kw)))
    monkeypatch.setattr(trainer, "validation_losses", scripted([0.1]))
    _train_killed_after_first_checkpoint(_config(demos_file, tmp_path / "part", **kw), monkeypatch)
    monkeypatch.setattr(trainer, "validation_losses", scripted([0.4, 0.3]))
    resumed = _ckpt(train(_config(demos_file, tmp_path / "part", resume=True, **kw)))
    assert full["kept_step"] == resumed["kept_step"] == 2 and resumed["step"] == 6
    for k in full["model"]:
        assert torch.equal(full["model"][k], resumed["model"][k]), k
        assert torch.equal(full["raw_model"][k], resumed["raw_model"][k]), k


def _spike_at(monkeypatch, spike_steps, factor=1e4):
    """Multiply the training loss (and so its gradient) of the given 1-based training steps by ``factor``: a loss
    spike as a bad batch makes one. Validation batches (eval mode) are left alone."""
    import spartn.policy.trainer as trainer

    real = _REAL_BATCH_LOSS  # not trainer's attribute: an earlier _spike_at may have replaced it
    seen = {"n": 0}

    def spiky(model, *a, **kw):
        loss, parts = real(model, *a, **kw)
        if not model.training:
            return loss, parts
        seen["n"] += 1
        if seen["n"] in spike_steps:
            loss = loss * factor
        return loss, parts

    monkeypatch.setattr(trainer, "_batch_loss", spiky)
    return seen


def test_last_stable_skips_the_checks_a_loss_spike_spoils(tmp_path, demos_file, monkeypatch):
    """keep="last-stable": a spike at step 5 of 6 makes the window of the check at step 6 far above the floor, so
    the policy is the step-4 check's weights, bit for bit a 4-step run's; without a spike it is the last weights."""
    from spartn.policy.trainer import STABLE_FACTOR

    _spike_at(monkeypatch, {5})
    spiked = _ckpt(train(_config(demos_file, tmp_path / "spiked", keep="last-stable")))
    checks = [r for r in spiked["log"] if "window_loss" in r]
    assert [r["step"] for r in checks] == [2, 4, 6]
    floor = min(r["window_loss"] for r in checks[:2])
    assert checks[2]["window_loss"] > STABLE_FACTOR * floor  # the spike's window
    _spike_at(monkeypatch, set())
    four = _ckpt(train(_config(demos_file, tmp_path / "four", steps=4, keep="last")))
    calm = _ckpt(train(_config(demos_file, tmp_path / "calm", keep="last-stable")))
    last = _ckpt(train(_config(demos_file, tmp_path / "last", keep="last")))
    assert spiked["kept_step"] == 4 and spiked["step"] == 6 and calm["kept_step"] == 6
    for k in four["model"]:
        assert torch.equal(spiked["model"][k], four["model"][k]), k
        assert torch.equal(calm["model"][k], last["model"][k]), k
    assert any(not torch.equal(spiked["raw_model"][k], four["model"][k]) for k in four["model"])


def test_last_stable_returns_once_the_loss_heals(tmp_path, demos_file, monkeypatch):
    """A spike early in a run (step 3 of 8) spoils only the check after it (step 4): the later checks' windows are
    back within STABLE_FACTOR of the floor, so they are stable again and the policy is the last weights."""
    from spartn.policy.trainer import STABLE_FACTOR

    _spike_at(monkeypatch, {3})
    spiked = _ckpt(train(_config(demos_file, tmp_path / "spiked", steps=8, keep="last-stable")))
    windows = {r["step"]: r["window_loss"] for r in spiked["log"] if "window_loss" in r}
    assert sorted(windows) == [2, 4, 6, 8]
    assert windows[4] > STABLE_FACTOR * windows[2]  # the spike's window
    assert max(windows[6], windows[8]) <= STABLE_FACTOR * min(windows[2], windows[6])
    assert spiked["kept_step"] == 8
    for k, v in spiked["model"].items():
        assert torch.equal(v, spiked["raw_model"][k]), k


def test_last_stable_resumes_its_window_across_a_kill(tmp_path, demos_file, monkeypatch):
    """The floor and the half-filled window of a checkpoint between two checks (step 3; checks at 2, 4, 6) go into
    the checkpoint: the resumed run keeps the same step and weights as an uninterrupted one."""
    kw = {"keep": "last-stable", "ckpt_every": 3}
    _spike_at(monkeypatch, {5})
    full = _ckpt(train(_config(demos_file, tmp_path / "full", **kw)))
    _spike_at(monkeypatch, {5})
    _train_killed_after_first_checkpoint(_config(demos_file, tmp_path / "part", **kw), monkeypatch)
    _spike_at(monkeypatch, {2})  # the resumed run counts its steps from 4: its second step is step 5
    resumed = _ckpt(train(_config(demos_file, tmp_path / "part", resume=True, **kw)))
    assert full["kept_step"] == resumed["kept_step"] == 4 and resumed["step"] == 6
    assert [r["window_loss"] for r in full["log"] if "window_loss" in r] == \
        [r["window_loss"] for r in resumed["log"] if "window_loss" in r]
    for k in full["model"]:
        assert torch.equal(full["model"][k], resumed["model"][k]), k
