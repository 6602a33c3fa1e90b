"""The runner hands the profile's ``train.time_input`` / ``train.horizon`` to every BC and DAgger job it builds."""

from __future__ import annotations

import pytest

import spartn.distributed
import spartn.sim.collect
from spartn.eval.dagger import DaggerConfig
from spartn.experiments import load_profile, run_experiment
from spartn.experiments.runner import Cache
from spartn.policy import TrainConfig
from spartn.sim.collect import code_fingerprint


class _Stop(Exception):
    pass


def _jobs(tmp_path, monkeypatch, overrides) -> dict:
    """The train and DAgger jobs the runner would run (collection marked done, nothing executed)."""
    captured = {}

    def fake_map_jobs(fn, jobs, desc="jobs", **kwargs):
        captured[desc] = [{k: v for k, v in j.items() if not k.startswith("_")} for j in jobs]
        if desc == "dagger":
            raise _Stop  # the eval stage would need real checkpoints
        return []

    monkeypatch.setattr(spartn.distributed, "map_jobs", fake_map_jobs)

    def no_collect(*args, **kwargs):
        raise AssertionError("the collect marked done ran anyway: its key no longer matches the runner's")

    monkeypatch.setattr(spartn.sim.collect, "collect", no_collect)
    overrides = ["methods.run=['bc','dagger']", "collect.dart_episodes=0", *overrides]
    config = load_profile("quick", overrides)
    key = {"collect": config["collect"], "dart": False, "sim_code": code_fingerprint()}  # the runner's collect key
    Cache.mark(tmp_path / "collect", key, {"demos": 1})
    with pytest.raises(_Stop):
        run_experiment("quick", tmp_path, overrides, quiet=True)
    return captured


def test_time_input_reaches_training_and_dagger(tmp_path, monkeypatch):
    jobs = _jobs(tmp_path, monkeypatch, ["train.time_input=true", "train.horizon=12"])
    (train,), (dagger,) = jobs["train"], jobs["dagger"]
    assert (train["time_input"], train["horizon"]) == (True, 12)
    assert (dagger["time_input"], dagger["horizon"]) == (True, 12)
    # The jobs are what the workers build their configs from.
    assert TrainConfig(**train).time_input and DaggerConfig(**dagger).horizon == 12


def test_time_input_off_leaves_the_jobs_as_before(tmp_path, monkeypatch):
    jobs = _jobs(tmp_path, monkeypatch, [])
    assert "time_input" not in jobs["train"][0] and "time_input" not in jobs["dagger"][0]
    assert TrainConfig(**jobs["train"][0]).time_input is False
