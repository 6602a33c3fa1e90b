"""The `paper` profile end to end at a toy size on `--ray local`, on the CPU (issue 21's "done when").

The bundled profile, shrunk only through `--set` (and `--workers 1`, `--device cpu`, the flags its header names for a
machine without CUDA), runs every method it lists. Every unit of the collect, NeRF, augment, train, DAgger and eval
stages is a Ray task (an episode of the expert and of the DART collection, a field, a demo's augmented set, a policy,
an evaluation): each ran in a Ray worker process, asked for its stage's `[resources]` with no GPU share, and the leaky
stages (DAgger, eval) got a fresh worker per task. The report runs in the driver, as on any `--ray` run. No GPU is
visible, to the driver or to Ray.

The toy trains the conv encoder (`train.encoder=conv`, the CPU default), not the profile's ResNet-18: with ResNet-18
every Ray worker imports torchvision (~4 s of CPU here) and writes or reads ~140 MB checkpoints (1.5 GB a run): the
test's processes used 327 s of CPU against 175-209 s with conv, 262 s against 131-175 s of wall time beside other jobs
on the 2-core machine. ResNet-18 with `train.weights` through the
runner, DAgger and the freeze is tested in tests/experiments/test_config.py, tests/eval/test_dagger.py and
tests/policy/test_trainer.py.
"""

from __future__ import annotations

import json
import os

import pytest

from spartn.experiments import load_profile, parse_method
from tests.cli_run import run_main
from tests.ray_local import local_ray

pytestmark = pytest.mark.slow

#: The profile at a toy size: one training object (the 900-object set reads 895 meshes each time it is resolved), one
#: expert, one DART and one held-out DART demo at 32 px, 5 NeRF steps, N_aug 1, 5 BC steps of the conv encoder, one
#: seed, one DAgger round of one rollout, and one episode per method on one held-out set (each evaluation is a fresh
#: Ray worker).
TOY = [
    "collect.objects=random_000",
    "collect.episodes=1",
    "collect.dart_episodes=1",
    "report.heldout_dart_episodes=1",
    "collect.image_size=32",
    "nerf.steps=5",
    "augment.n_aug=1",
    "train.encoder=conv",
    "train.steps=5",
    "train.batch=4",
    "experiment.seeds=[0]",
    "dagger.rounds=1",
    "dagger.episodes_per_round=1",
    "eval.sets=['heldout-ood']",
    "eval.trials=1",
    "eval.max_objects=1",
    "eval.videos=0",
]

#: The Ray stages of the runner, by the progress label map_jobs gets, and their [resources] entry.
STAGE_OF = {"collect": "collect", "collect (DART)": "collect", "fitting fields": "nerf",
            "augment (homography)": "augment", "augment (nerf)": "augment",
            "augment (oracle)": "augment", "train": "train", "dagger": "dagger", "eval": "eval",
            "offline action error": "report"}


@pytest.fixture
def cpu_ray(tmp_path_factory, monkeypatch):
    """A private local Ray cluster without GPUs, started once for the run: `--ray local` reuses a running one (each
    stage would otherwise start and stop its own: 9-15 s each beside other jobs here). 4 CPUs: the profile's train
    tasks ask for 4 (so would the cluster `--ray local --workers 1` starts for the train stage)."""
    monkeypatch.setenv("CUDA_VISIBLE_DEVICES", "")  # no GPU for the driver, nor for the workers it starts
    with local_ray(tmp_path_factory.mktemp("ray"), 4, num_gpus=0) as ray:  # the workers inherit both variables
        yield ray


def test_the_paper_profile_runs_end_to_end_on_ray_local_on_the_cpu(tmp_path, monkeypatch, capsys, cpu_ray):
    import spartn.distributed as distributed

    assert cpu_ray.cluster_resources().get("GPU", 0) == 0

    calls = []
    real_map_ray = distributed._map_ray

    def spy(fn, jobs, workers, ray_address, request, desc, quiet):
        def traced(job):  # a closure: cloudpickle sends it whole, and it calls the stage's own job function
            import ray

            return os.getpid(), ray.get_runtime_context().get_assigned_resources(), fn(job)

        done = real_map_ray(traced, jobs, workers, ray_address, request, desc, quiet)
        calls.append({"desc": desc, "address": ray_address, "request": request, "jobs": len(jobs),
                      "pids": [pid for pid, _, _ in done], "assigned": [res for _, res, _ in done]})
        return [result for _, _, result in done]

    monkeypatch.setattr(distributed, "_map_ray", spy)
    out = tmp_path / "run"
    sets = [arg for o in TOY for arg in ("--set", o)]
    code, stdout, stderr = run_main(monkeypatch, capsys, "experiment", "paper", "--out", out, "--ray", "local",
                                    "--device", "cpu", "--workers", "1", "--quiet", *sets)
    assert code == 0, stderr

    profile = load_profile("paper")
    methods = profile["methods"]["run"]
    assert len(methods) == 10
    # results.json and the printed Table 1: a row for every method of the profile
    results = json.loads((out / "results.json").read_text())
    assert set(results["methods"]) == set(methods)
    for cell in results["methods"].values():
        assert set(cell) == {"heldout-ood"} and len(cell["heldout-ood"]["seeds"]) == 1
        assert 0.0 <= cell["heldout-ood"]["mean"] <= 1.0
    assert all(f"| {m} | RGB |" in stdout for m in methods)
    assert set(results["diagnostics"]["action_error"]) == set(methods)
    assert results["diagnostics"]["action_error_data"] == "heldout-dart.hdf5"  # the profile's held-out DART demos
    timings = json.loads((out / "timings.json").read_text())
    assert set(timings) == {"collect", "heldout-dart", "nerf", "augment", "train", "eval", "report"}

    # every unit of every Ray stage went through `--ray local`, as a task in a Ray worker
    by_desc = {c["desc"]: c for c in calls}
    # one map per stage, and DART's collect twice: its training demos, then the held-out ones
    assert sorted(c["desc"] for c in calls) == sorted([*STAGE_OF, "collect (DART)"])
    n_bc = sum(parse_method(m).data != "dagger" for m in methods)
    expected_jobs = {"collect": 1, "collect (DART)": 1, "fitting fields": 1, "augment (homography)": 1,
                     "augment (nerf)": 1, "augment (oracle)": 1,
                     "train": n_bc, "dagger": 1, "eval": len(methods),
                     "offline action error": len(methods)}
    assert {d: c["jobs"] for d, c in by_desc.items()} == expected_jobs
    for desc, c in by_desc.items():
        stage = profile["resources"][STAGE_OF[desc]]
        assert c["address"] == "local" and os.getpid() not in c["pids"], desc
        # the profile's per-stage request, with no GPU share on the CPU, and Ray gave each task just that
        assert c["request"]["num_cpus"] == stage["cpus"] and c["request"]["num_gpus"] == 0, desc
        assert all(res == {"CPU": stage["cpus"]} for res in c["assigned"]), (desc, c["assigned"])
        if STAGE_OF[desc] in ("dagger", "eval"):  # leaky: a fresh worker process per task
            assert c["request"]["max_calls"] == 1 and len(set(c["pids"])) == len(c["pids"]), desc
        else:  # a collect worker keeps its scene across episodes; the other stages' workers are reused too
            assert "max_calls" not in c["request"], desc

    # the CPU reached every training, in the Ray workers
    config = json.loads((out / "config.json").read_text())
    assert config["nerf"]["device"] == config["train"]["device"] == "cpu"
    trained = [out / "policies" / m / "seed_0" for m in methods if m != "dagger"]
    trained += sorted((out / "policies" / "dagger" / "seed_0").glob("round_*"))
    assert len(trained) == n_bc + 1  # DAgger's round 0 is the seed's BC policy (no round_0/); round 1 retrains
    for folder in trained:
        tc = json.loads((folder / "config.json").read_text())["train"]
        assert (tc["encoder"], tc["device"]) == ("conv", "cpu"), folder
