"""The farm: map_jobs gives the same results serially, on a process pool and on Ray; fit_many caches per demo
and gives the same fields on the pool and on Ray for the same seed."""

from __future__ import annotations

import dataclasses
import os

import numpy as np
import pytest
import torch

from spartn.distributed import Resources, default_num_gpus, map_jobs, ray_request, spread_devices, task_threads
from tests.ray_local import local_ray


def square_plus_seed(job):
    rng = np.random.default_rng(job["seed"])
    return job["x"] ** 2 + int(rng.integers(0, 1000))


def fail_on_three(x):
    if x == 3:
        raise RuntimeError("job 3 failed")
    return x


JOBS = [{"x": i, "seed": 10 + i} for i in range(5)]


@pytest.fixture(scope="module")
def ray_cluster(tmp_path_factory):
    with local_ray(tmp_path_factory.mktemp("ray"), 2,
                   runtime_env={"env_vars": {"RAY_AUTH_MODE": "disabled"}}) as ray:
        yield ray


def test_serial_and_pool_agree_in_job_order():
    serial = map_jobs(square_plus_seed, JOBS, workers=1, quiet=True)
    assert serial == [square_plus_seed(j) for j in JOBS]
    assert map_jobs(square_plus_seed, JOBS, workers=2, quiet=True) == serial


def test_job_errors_propagate():
    with pytest.raises(RuntimeError, match="job 3"):
        map_jobs(fail_on_three, list(range(5)), workers=1, quiet=True)


def test_gpu_request_is_zero_without_cuda():
    expected = 0.5 if torch.cuda.is_available() else 0.0
    assert default_num_gpus(2) == expected


def test_gpu_share_follows_the_stage_device_not_the_driver():
    """A CUDA stage asks for 1/workers of a GPU even from a driver without CUDA (its tasks run on GPU nodes); a CPU
    stage never holds a share, whatever its [resources] say."""
    assert default_num_gpus(4, "cuda") == 0.25 and default_num_gpus(4, "cuda:1") == 0.25
    assert default_num_gpus(4, "cpu") == 0.0
    assert ray_request(4, device="cuda") == {"num_cpus": 1.0, "num_gpus": 0.25}
    assert ray_request(4, Resources(cpus=2, gpus=1), device="cuda") == {"num_cpus": 2.0, "num_gpus": 1.0}
    assert ray_request(4, Resources(gpus=0.5), device="cpu")["num_gpus"] == 0.0
    assert ray_request(2, Resources(gpus=0.5), fresh_process=True, device="cuda") == {
        "num_cpus": 1.0, "num_gpus": 0.5, "max_calls": 1}  # leaky stages: a fresh Ray worker per task
    assert ray_request(2, Resources(gpus=0.5), num_gpus_per_task=0.125, device="cuda")["num_gpus"] == 0.125
    with pytest.raises(ValueError, match="jobs on cuda ask Ray for 0 GPUs"):
        ray_request(2, Resources(gpus=0), device="cuda")


def test_resources_from_a_profile_table_are_checked():
    assert Resources.from_dict({"gpus": 0.25, "cpus": 2}) == Resources(cpus=2.0, gpus=0.25)
    assert Resources.from_dict(None) == Resources(cpus=1.0, gpus=None)
    with pytest.raises(ValueError, match=r"resources\.nerf: unknown key\(s\) gpu \(have cpus, gpus\)"):
        Resources.from_dict({"gpu": 1}, "resources.nerf")
    with pytest.raises(ValueError, match="need cpus > 0"):
        Resources.from_dict({"cpus": 0})


def test_local_gpus_are_dealt_round_robin():
    """On a local pool plain `cuda` jobs spread over every visible GPU (fake list: no GPU here); an explicit index,
    the CPU, no device, and Ray (where each task sees only its own GPU, as `cuda`) keep what they asked."""
    two = ["cuda:0", "cuda:1"]
    assert spread_devices("cuda", 5, available=two) == ["cuda:0", "cuda:1", "cuda:0", "cuda:1", "cuda:0"]
    assert spread_devices("cuda", 3, ray_address="local", available=two) == ["cuda"] * 3
    assert spread_devices("cuda:1", 2, available=two) == ["cuda:1", "cuda:1"]
    assert spread_devices("cpu", 2, available=two) == ["cpu", "cpu"]
    assert spread_devices(None, 2, available=two) == [None, None]
    assert spread_devices("cuda", 2, available=[]) == ["cuda", "cuda"]
    assert spread_devices("cuda", 0, available=two) == []


def test_threads_come_from_the_task_cpus_on_ray():
    assert task_threads(4, "local", Resources(cpus=3)) == 3
    assert task_threads(4, "ray://head:10001", Resources(cpus=0.5)) == 1
    assert task_threads(4, "local") == 1
    assert task_threads(2) == max(1, (os.cpu_count() or 1) // 2)


def _synthetic_dataset(path, n_demos=2, size=24, n_views=6):
    """A DESIGN §3 file whose demos are approach views of the synthetic PyBullet scene."""
    from spartn.bench.scenes import ObjectScene
    from spartn.data import CameraInfo, DatasetMeta, Demo, write_demos
    from spartn.geometry import DEFAULT_ACTION_SCALE, invert

    T_ee_cam = np.eye(4)
    demos = []
    for i in range(n_demos):
        with ObjectScene(seed=20 + i, size=size) as scene:
            v = scene.demo_views(n_views)
        actions = np.zeros((n_views, 7))
        actions[:, 6] = -1.0
        actions[-1, 6] = 1.0  # the gripper closes at the last step: static window = the first n_views-1
        demos.append(Demo(name=f"demo_{i}", images=v.images, T_world_ee=v.T_world_cam @ invert(T_ee_cam),
                          actions=actions))
    camera = CameraInfo(K=v.K, T_ee_cam=T_ee_cam, height=size, width=size)
    meta = DatasetMeta(camera=camera, gripper_mask=v.mask, action_scale=DEFAULT_ACTION_SCALE)
    return write_demos(path, demos, meta)


def _farm_config():
    from tests.nerf.conftest import tiny_config

    return tiny_config(steps=15, rays_per_step=512, grid_schedule=((0.0, 24),), occupancy_res=24)


def test_fit_many_pool_and_ray_identical_and_cached(tmp_path, ray_cluster):
    from spartn.nerf import Field, fit_many

    data = _synthetic_dataset(tmp_path / "demos.hdf5")
    cfg = _farm_config()
    pool = fit_many(data, None, tmp_path / "pool", cfg, workers=2, quiet=True)
    # Ray is already initialised by the fixture (temp dir, no dashboard, 2 CPUs): map_jobs reuses it.
    on_ray = fit_many(data, None, tmp_path / "ray", cfg, workers=2, ray_address="local", quiet=True)
    assert list(pool) == list(on_ray) == ["demo_0", "demo_1"]
    for name in pool:
        a, b = Field.load(pool[name], device="cpu"), Field.load(on_ray[name], device="cpu")
        assert a.input_hash == b.input_hash
        assert torch.equal(a.density, b.density) and torch.equal(a.features, b.features)
        assert a.info["train_steps"] == list(range(5))

    # A second run reuses every cached field; a deleted one (a killed run) is refitted alone.
    mtimes = {n: p.stat().st_mtime_ns for n, p in pool.items()}
    pool["demo_1"].unlink()
    again = fit_many(data, [0, 1], tmp_path / "pool", cfg, workers=1, quiet=True)
    assert again["demo_0"].stat().st_mtime_ns == mtimes["demo_0"]
    assert again["demo_1"].exists()
    refit = Field.load(again["demo_1"], device="cpu")
    assert torch.equal(refit.density, Field.load(on_ray["demo_1"], device="cpu").density)

    # A different config is a different input: the cache misses.
    other = fit_many(data, [0], tmp_path / "pool", dataclasses.replace(cfg, seed=5), quiet=True)
    assert other["demo_0"].stat().st_mtime_ns != mtimes["demo_0"]


def _pid(_job) -> int:
    import os

    return os.getpid()


def test_fresh_process_gives_every_job_its_own_process():
    from spartn.distributed import map_jobs

    assert len(set(map_jobs(_pid, range(4), workers=2, quiet=True, fresh_process=True))) == 4
    assert len(set(map_jobs(_pid, range(4), workers=2, quiet=True))) <= 2


def test_usable_threads_never_exceed_the_cores_this_process_may_use(monkeypatch):
    """A Ray task's cpus can exceed the node's cores (a cluster started with more logical CPUs than it has): its
    torch threads stop at the process's CPU affinity, and an unset or zero request is one thread."""
    import os

    from spartn.distributed import usable_threads

    monkeypatch.setattr(os, "sched_getaffinity", lambda pid: {0, 1}, raising=False)
    assert usable_threads(4) == 2
    assert usable_threads(2) == 2
    assert usable_threads(1) == 1
    assert usable_threads(None) == 1 and usable_threads(0) == 1
    monkeypatch.setattr(os, "sched_getaffinity", lambda pid: set(range(16)), raising=False)
    assert usable_threads(4) == 4


def test_every_node_is_asked_whether_it_sees_the_run_folder(tmp_path, ray_cluster):
    from spartn.distributed import nodes_without

    token = tmp_path / "token"
    token.write_text("abc")
    assert nodes_without(str(token), "abc") == []
    assert len(nodes_without(str(token), "another run's token")) == 1  # the one node of this cluster
    assert len(nodes_without(str(tmp_path / "absent"), "abc")) == 1


def test_a_remote_cluster_that_does_not_see_the_run_folder_fails_in_one_line_and_leaves_no_token(
        tmp_path, ray_cluster, monkeypatch):
    import spartn.distributed as dist

    seen = {}

    def one_node_blind(path, text):
        seen["token"] = (path, open(path).read() == text)  # the driver wrote it before asking
        return ["10.0.0.7"]

    monkeypatch.setattr(dist, "nodes_without", one_node_blind)
    monkeypatch.setattr(dist, "_SHARED", {})
    with pytest.raises(ValueError, match=r"^--ray 10\.0\.0\.1:6379: node\(s\) 10\.0\.0\.7 do not see .*run") as err:
        dist.check_shared_folder(tmp_path / "run", "10.0.0.1:6379")
    assert "\n" not in str(err.value) and seen["token"][1]
    assert not list((tmp_path / "run").iterdir())  # the token is gone
    # Without Ray, or on our own local cluster, there is nothing to check and nothing is written.
    for address in (None, "local"):
        dist.check_shared_folder(tmp_path / "none", address)
    assert not (tmp_path / "none").exists()


def test_a_folder_inside_one_found_shared_is_not_asked_again(tmp_path, ray_cluster, monkeypatch):
    """The experiment checks its run folder, then collect, fit-nerf and augment their sub-folders of it."""
    import spartn.distributed as dist

    asked = []
    monkeypatch.setattr(dist, "nodes_without", lambda path, text: asked.append(path) or [])
    monkeypatch.setattr(dist, "_SHARED", {})
    dist.check_shared_folder(tmp_path / "run", "10.0.0.1:6379")
    dist.check_shared_folder(tmp_path / "run" / "collect", "10.0.0.1:6379")
    dist.check_shared_folder(tmp_path / "run", "10.0.0.1:6379")
    assert len(asked) == 1
    dist.check_shared_folder(tmp_path / "other", "10.0.0.1:6379")  # a sibling, and another cluster, are asked
    dist.check_shared_folder(tmp_path / "run", "10.0.0.2:6379")
    assert len(asked) == 3
