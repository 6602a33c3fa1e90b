"""The runner's train unit resumes a policy killed mid-training from its checkpoint (issue 20), only under its key."""

from __future__ import annotations

import json

import pytest
import torch

from spartn.experiments.runner import STARTED, _digest, _train_job
from tests.policy.synthetic import SMALL_NET, write_synthetic


def _job(data, out, **kw) -> dict:
    base = {"data": str(data), "out": str(out), "steps": 6, "batch": 16, "lr": 1e-3, "seed": 0, "quiet": True,
            "log_every": 2, "eval_every": 2, "ckpt_every": 3, **SMALL_NET}
    job = {**base, **kw}
    return {**job, "_unit": str(out), "_key": {"job": {k: v for k, v in job.items() if k != "out"}}}


def _weights(path) -> dict:
    return torch.load(path, weights_only=False)["model"]


def _kill_after_first_checkpoint(job, monkeypatch) -> None:
    import spartn.policy.trainer as trainer

    real = trainer._atomic_save
    calls = {"n": 0}

    def save_then_die(obj, path):
        real(obj, path)
        calls["n"] += 1
        raise KeyboardInterrupt

    monkeypatch.setattr(trainer, "_atomic_save", save_then_die)
    with pytest.raises(KeyboardInterrupt):
        _train_job(job)
    monkeypatch.setattr(trainer, "_atomic_save", real)
    assert calls["n"] == 1


def test_a_killed_policy_resumes_from_its_checkpoint_with_the_uninterrupted_weights(tmp_path, monkeypatch):
    data = write_synthetic(tmp_path / "demos.hdf5")
    full = _weights(_train_job(_job(data, tmp_path / "full")))

    job = _job(data, tmp_path / "killed")
    _kill_after_first_checkpoint(job, monkeypatch)
    unit = tmp_path / "killed"
    assert torch.load(unit / "checkpoint.pt", weights_only=False)["step"] == 3
    assert json.loads((unit / STARTED).read_text())["key"] == _digest(job["_key"])
    assert not (unit / "done.json").exists()

    import spartn.policy.trainer as trainer

    batches = []
    real_sample = trainer.MixedSampler.sample
    monkeypatch.setattr(trainer.MixedSampler, "sample", lambda self: batches.append(1) or real_sample(self))
    resumed = _weights(_train_job(job))
    assert len(batches) == 3  # steps 4-6 only
    for k in full:
        assert torch.equal(full[k], resumed[k]), k
    assert (unit / "done.json").exists() and not (unit / STARTED).exists()


def test_a_checkpoint_left_by_other_settings_is_trained_over_not_resumed(tmp_path, monkeypatch):
    """A unit whose key changed (here the seed) must not continue the old run, nor fail on its checkpoint."""
    data = write_synthetic(tmp_path / "demos.hdf5")
    unit = tmp_path / "unit"
    _kill_after_first_checkpoint(_job(data, unit, seed=1), monkeypatch)
    fresh = _weights(_train_job(_job(data, tmp_path / "fresh", seed=0)))
    over = _weights(_train_job(_job(data, unit, seed=0)))
    for k in fresh:
        assert torch.equal(fresh[k], over[k]), k
