"""Two simulated Ray nodes with fake GPUs (ray.cluster_utils.Cluster): every stage's tasks ask for what its
[resources] say, CUDA tasks get their GPU share and Ray's CUDA_VISIBLE_DEVICES, CPU stages hold no GPU, and leaky
stages get a fresh worker process per task.

Opt-in (``SPARTN_RAY_CLUSTER=1``): starting two Ray nodes took 22 s and the test 41 s under nice on the shared
2-core machine (load 10), past the suite's per-test budget. The requests themselves are checked without Ray in
tests/test_distributed.py (``ray_request``).
"""

from __future__ import annotations

import os
import time

import pytest

from spartn.distributed import Resources, map_jobs

pytestmark = [pytest.mark.slow, pytest.mark.skipif(os.environ.get("SPARTN_RAY_CLUSTER") != "1",
                                                   reason="two Ray nodes take ~40 s here: set SPARTN_RAY_CLUSTER=1")]


def report(job) -> dict:
    import ray

    time.sleep(job["sleep"])  # long enough that the four tasks overlap and must use both nodes
    ctx = ray.get_runtime_context()
    return {"resources": ctx.get_assigned_resources(), "node": ctx.get_node_id(), "pid": os.getpid(),
            "cuda_visible": os.environ.get("CUDA_VISIBLE_DEVICES"), "gpu_ids": ray.get_gpu_ids()}


@pytest.fixture(scope="module")
def two_nodes(tmp_path_factory):
    os.environ["RAY_AUTH_MODE"] = "disabled"  # before the import (see tests/test_distributed.py)
    ray = pytest.importorskip("ray")
    from ray.cluster_utils import Cluster

    if ray.is_initialized():
        ray.shutdown()
    # No token auth: it would write ~/.ray/auth_token, and the tests write nothing to the home folder.
    cluster = Cluster(initialize_head=True, enable_token_auth=False,
                      head_node_args={"num_cpus": 2, "num_gpus": 1, "include_dashboard": False})
    cluster.add_node(num_cpus=2, num_gpus=1)
    ray.init(address=cluster.address, log_to_driver=False)
    cluster.wait_for_nodes()
    yield cluster
    ray.shutdown()
    cluster.shutdown()


def test_stage_requests_on_two_gpu_nodes(two_nodes):
    jobs = [{"sleep": 1.5}] * 4
    # A NeRF-like stage on CUDA: half a GPU and one CPU each, so the four tasks fill both nodes at once.
    nerf = map_jobs(report, jobs, workers=4, ray_address=two_nodes.address, quiet=True,
                    resources=Resources(cpus=1, gpus=0.5), device="cuda")
    assert all(r["resources"] == {"CPU": 1.0, "GPU": 0.5} for r in nerf)
    assert len({r["node"] for r in nerf}) == 2
    assert all(r["cuda_visible"] == "0" and len(r["gpu_ids"]) == 1 for r in nerf)  # each node's one fake GPU
    # An evaluation-like stage on the CPU asks for no GPU even if its table says one, and is leaky: one process each.
    ev = map_jobs(report, [{"sleep": 0.0}] * 3, workers=3, ray_address=two_nodes.address, quiet=True,
                  resources=Resources(cpus=1, gpus=0.5), device="cpu", fresh_process=True)
    assert all(r["resources"] == {"CPU": 1.0} and r["gpu_ids"] == [] for r in ev)
    assert len({r["pid"] for r in ev}) == 3
    # A CUDA stage with no GPU share is refused up front: it would land on some node's cuda:0 outside Ray's books.
    with pytest.raises(ValueError, match="ask Ray for 0 GPUs"):
        map_jobs(report, jobs, workers=4, ray_address=two_nodes.address, quiet=True,
                 resources=Resources(gpus=0), device="cuda")


def test_every_node_of_the_cluster_sees_a_shared_run_folder(two_nodes, tmp_path):
    from spartn.distributed import check_shared_folder, nodes_without

    check_shared_folder(tmp_path / "run", two_nodes.address)  # one machine: both nodes share its disk
    assert not list((tmp_path / "run").iterdir())
    assert len(nodes_without(str(tmp_path / "run" / "absent"), "x")) == 2  # one task on each node asked
