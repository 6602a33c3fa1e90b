"""``collect`` on Ray (``ray_address``): one task per episode, the same file as in this process, resumable.

Small on purpose, as tests/sim/test_collect_resume.py: two episodes of the earlier (``capped``) expert at 16² px on
a private 2-CPU Ray cluster started once for the module (as tests/test_distributed.py's).
"""

from __future__ import annotations

import os
import shutil

import numpy as np
import pytest

import spartn.sim.collect as collect_mod
from spartn.data import load_demos
from spartn.data.shards import shard_dir, shard_path
from spartn.distributed import Resources
from spartn.sim.benchmarks import scene_config
from spartn.sim.collect import collect
from spartn.sim.objects import resolve_objects
from tests.cli_run import run_main
from tests.ray_local import local_ray

pytestmark = pytest.mark.slow

OBJECTS, EPISODES, SEED = "random_010,duck", 2, 4
ARGS = dict(objects=resolve_objects(OBJECTS), episodes=EPISODES, seed=SEED, image_size=16, expert="capped",
            quiet=True)


@pytest.fixture(scope="module")
def ray_cluster(tmp_path_factory):
    with local_ray(tmp_path_factory.mktemp("ray"), 2, num_gpus=0) as ray:
        yield ray


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """The collection in this process (workers=1), its shards kept."""
    return collect(out=tmp_path_factory.mktemp("ref") / "demos.hdf5", keep_shards=True, **ARGS)


@pytest.fixture
def ray_calls(monkeypatch):
    """Every map_jobs call that went to Ray: its request, its jobs and the pid that ran each one."""
    import spartn.distributed as distributed

    calls, real = [], distributed._map_ray

    def spy(fn, jobs, workers, ray_address, request, desc, quiet):
        def traced(job):
            return os.getpid(), fn(job)

        done = real(traced, jobs, workers, ray_address, request, desc, quiet)
        calls.append({"desc": desc, "request": request, "episodes": [ep[0] for _, ep in jobs],
                      "pids": [pid for pid, _ in done]})
        return [result for _, result in done]

    monkeypatch.setattr(distributed, "_map_ray", spy)
    return calls


def test_a_ray_collection_writes_the_bytes_of_the_one_in_this_process(tmp_path, ray_cluster, ray_calls, reference):
    out = tmp_path / "demos.hdf5"
    collect(out=out, workers=2, ray_address="local", resources=Resources(cpus=1, gpus=0.5), **ARGS)
    assert out.read_bytes() == reference.read_bytes()
    got, _ = load_demos(out)
    want, _ = load_demos(reference)
    assert [d.name for d in got] == [f"demo_{i}" for i in range(EPISODES)]
    for g, w in zip(got, want, strict=True):
        np.testing.assert_array_equal(g.images, w.images)
        np.testing.assert_array_equal(g.actions, w.actions)
        np.testing.assert_array_equal(g.T_world_ee, w.T_world_ee)
    # one Ray task per episode, in Ray workers, with the stage's CPUs, never a GPU, and no fresh worker per task
    (call,) = ray_calls
    assert call["desc"] == "collect" and sorted(call["episodes"]) == list(range(EPISODES))
    assert call["request"] == {"num_cpus": 1.0, "num_gpus": 0.0}
    assert os.getpid() not in call["pids"]
    assert list(tmp_path.iterdir()) == [out]  # the shards went with the merge


def test_spartn_collect_on_ray_resumes_from_the_finished_shards(tmp_path, monkeypatch, capsys, ray_cluster,
                                                                  ray_calls, reference):
    out = tmp_path / "demos.hdf5"
    shard_dir(out).mkdir()
    shutil.copy2(shard_path(reference, "demo_0"), shard_path(out, "demo_0"))
    code, stdout, stderr = run_main(monkeypatch, capsys, "collect", "--objects", OBJECTS, "--episodes", EPISODES,
                                    "--seed", SEED, "--image-size", 16, "--expert", "capped", "--quiet",
                                    "--workers", 2, "--ray", "local", "--out", out)
    assert code == 0, stderr
    assert f"wrote {out}: {EPISODES} demos" in stdout
    (call,) = ray_calls
    assert call["episodes"] == [1]  # only the episode without a shard ran
    assert out.read_bytes() == reference.read_bytes()


def test_a_ray_worker_builds_its_scene_once_per_config_and_expert(tmp_path, monkeypatch, reference):
    """In one worker (here: this process), every episode of a (config, expert) uses one scene, whatever collection
    it belongs to; another config replaces it, closing the old one. Each shard is the one a fresh scene writes."""
    real = collect_mod.make_scene
    built = []

    def counted(config):
        scene = real(config)
        built.append(scene)
        return scene

    monkeypatch.setattr(collect_mod, "make_scene", counted)
    monkeypatch.setattr(collect_mod, "_WORKER", {})
    objs = ARGS["objects"]
    cfg, other = scene_config(objs, 16, 16, "policy"), scene_config(objs, 24, 24, "policy")
    (demo,), meta = load_demos(reference, ["demo_0"])
    key = collect_mod.collection_digest(objs, SEED, False, False, cfg.to_dict(), "capped")
    chosen = collect_mod.episode_objects(objs, EPISODES, SEED)

    def job(config, i, out):
        init = (config.to_dict(), "capped", meta, str(out), key)
        return init, (i, chosen[i].to_dict(), SEED, False, False, collect_mod.DART_STEPS, 0)

    out = tmp_path / "demos.hdf5"
    shard_dir(out).mkdir()
    assert collect_mod._ray_episode(job(cfg, 1, out))[0] == 1
    assert collect_mod._ray_episode(job(cfg, 0, out))[0] == 0
    assert len(built) == 1
    for i in range(EPISODES):
        (got,), _ = load_demos(shard_path(out, f"demo_{i}"), check=False)
        (want,), _ = load_demos(shard_path(reference, f"demo_{i}"), check=False)
        np.testing.assert_array_equal(got.images, want.images)
        np.testing.assert_array_equal(got.actions, want.actions)
    shard_dir(tmp_path / "other.hdf5").mkdir()
    collect_mod._ray_episode(job(other, 0, tmp_path / "other.hdf5"))
    assert len(built) == 2 and built[0]._closed and not built[1]._closed
    collect_mod._WORKER.pop("scene").close()
