"""Per-demonstration jobs on a local process pool or on a Ray cluster (Algorithm 1's outer loop over τ ∈ D).

:func:`map_jobs` is generic: NeRF fitting (:func:`spartn.nerf.fit_many`), augmentation and experiments all
farm their per-demo work through it. ``fn`` must be a module-level (picklable) function of one argument;
results come back in job order whatever the backend.

* ``workers <= 1`` and no Ray: run in this process (simplest to debug, no pickling).
* ``workers > 1``: a ``spawn`` process pool (torch and fork do not mix).
* ``ray_address``: ``"local"`` starts a private local cluster; anything else is passed to
  ``ray.init(address=...)``. One task per job; each task asks for a stage's :class:`Resources`: ``cpus``
  (default 1) and ``gpus`` (default: a 1/workers share of a GPU when the stage runs on CUDA, else 0, so
  CPU-only stages never hold GPU shares and schedule on CPU-only nodes). Ray sets ``CUDA_VISIBLE_DEVICES`` for a
  task that holds a GPU share, so ``cuda`` inside it is the GPU Ray gave it. If Ray is already initialised
  (e.g. by a test), that connection is reused.

Devices: on a local pool, :func:`spread_devices` deals ``cuda`` jobs out round-robin over the visible GPUs
(``cuda:0``, ``cuda:1``, …); on Ray every job keeps plain ``cuda`` (its own GPU). Torch threads per job come from
:func:`task_threads`: the task's ``cpus`` on Ray, ``cpu_count // workers`` on a local pool.
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

from spartn.progress import progress_bar


@dataclass(frozen=True)
class Resources:
    """What one task of a stage asks Ray for: ``cpus`` (also its torch threads there) and ``gpus`` (a share;
    None: :func:`default_num_gpus` for the stage's device). A profile's ``[resources]`` table sets them per stage,
    e.g. ``nerf = {gpus = 0.25, cpus = 2}``. The local pool ignores the request (it runs ``workers`` processes)."""

    cpus: float = 1.0
    gpus: float | None = None

    def __post_init__(self):
        if self.cpus <= 0 or (self.gpus is not None and self.gpus < 0):
            raise ValueError(f"resources: need cpus > 0 and gpus >= 0, got cpus={self.cpus} gpus={self.gpus}")

    @classmethod
    def from_dict(cls, d: dict | None, where: str = "resources") -> Resources:
        d = dict(d or {})
        unknown = set(d) - {"cpus", "gpus"}
        if unknown:
            raise ValueError(f"{where}: unknown key(s) {', '.join(sorted(unknown))} (have cpus, gpus)")
        return cls(cpus=float(d.get("cpus", 1.0)), gpus=None if d.get("gpus") is None else float(d["gpus"]))


def default_num_gpus(workers: int, device=None) -> float:
    """GPUs per Ray task when a stage does not say: 1/workers of one GPU when its jobs run on CUDA, else 0.

    ``device`` None (jobs that pick CUDA if they see one) falls back to whether *this* process sees CUDA, as before
    devices were passed: a driver without CUDA then asks for no GPU, so give such stages a device or ``gpus``."""
    if device is not None:
        import torch

        return 1.0 / max(1, workers) if torch.device(str(device)).type == "cuda" else 0.0
    try:
        import torch

        if torch.cuda.is_available():
            return 1.0 / max(1, workers)
    except ImportError:  # pragma: no cover - torch is a dependency
        pass
    return 0.0


def visible_devices(kind: str = "cuda") -> list[str]:
    """The ``cuda:<i>`` devices this process sees (empty without CUDA)."""
    import torch

    if kind != "cuda" or not torch.cuda.is_available():
        return []
    return [f"cuda:{i}" for i in range(torch.cuda.device_count())]


def spread_devices(device, n_jobs: int, ray_address: str | None = None,
                   available: Sequence[str] | None = None) -> list[str | None]:
    """The device of each of ``n_jobs`` jobs: plain ``cuda`` dealt round-robin over the local GPUs.

    On a local pool (``ray_address`` None) a ``cuda`` request without an index becomes ``available[i % n]`` for job
    i (default :func:`visible_devices`), so ``workers`` processes use every GPU instead of all sharing ``cuda:0``.
    On Ray, and for any other device (``cpu``, ``cuda:1``, None), every job keeps ``device`` as given: a Ray task
    sees only the GPU it was given, as ``cuda``.

    >>> spread_devices("cuda", 3, available=["cuda:0", "cuda:1"])
    ['cuda:0', 'cuda:1', 'cuda:0']
    >>> spread_devices("cpu", 2, available=["cuda:0", "cuda:1"])
    ['cpu', 'cpu']
    """
    if device is None or ray_address is not None or str(device) != "cuda":
        return [None if device is None else str(device)] * n_jobs
    devices = list(visible_devices() if available is None else available)
    if not devices:
        return ["cuda"] * n_jobs
    return [devices[i % len(devices)] for i in range(n_jobs)]


def usable_threads(requested: int | None) -> int:
    """``requested`` torch threads, at most the cores this process may run on (its CPU affinity), at least 1.

    Called where a job sets its threads, i.e. on the node that runs it: a Ray task's ``cpus`` can exceed the node's
    cores (a cluster started with more logical CPUs than it has, as the tests' 4-CPU cluster on a 2-core machine), and
    OpenMP threads beyond the cores spin against each other (a 5-step training took minutes on 4 threads there)."""
    try:
        cores = len(os.sched_getaffinity(0))
    except (AttributeError, OSError):  # not on Linux
        cores = os.cpu_count() or 1
    return max(1, min(int(requested or 1), cores))


def task_threads(workers: int, ray_address: str | None = None, resources: Resources | None = None) -> int:
    """Torch intra-op threads for one job: the task's CPUs on Ray (what Ray reserved for it), else this machine's
    cores shared by the pool's ``workers`` processes."""
    if ray_address is not None:
        return max(1, int(math.floor((resources or Resources()).cpus)))
    return max(1, (os.cpu_count() or 1) // max(1, workers))


def map_jobs(
    fn: Callable[[Any], Any],
    jobs: Sequence[Any],
    workers: int = 1,
    ray_address: str | None = None,
    num_gpus_per_task: float | None = None,
    desc: str = "jobs",
    quiet: bool = False,
    fresh_process: bool = False,
    resources: Resources | None = None,
    device=None,
) -> list[Any]:
    """Apply ``fn`` to every job, serially, on a process pool, or as Ray tasks; results in job order.

    Args:
        fn: picklable module-level function of one job.
        jobs: the job descriptions (picklable; keep them small — paths and indices, not arrays).
        workers: parallel processes (pool) or the expected concurrency (Ray, for the GPU fraction).
        ray_address: None (no Ray), ``"local"`` or a cluster address for ``ray.init``.
        num_gpus_per_task: Ray GPU request per task (overrides ``resources.gpus``); None → ``resources.gpus``,
            else :func:`default_num_gpus` for ``device``.
        desc: progress-bar label; quiet: no progress bar (also off when stderr is not a TTY).
        fresh_process: give every job its own process, so memory a job leaks dies with it: a pool process per
            job (``max_tasks_per_child=1``), on Ray a worker per task (``max_calls=1``). Simulator jobs use it as a
            bound: pybullet once kept explicit-vertex meshes over ``resetSimulation`` (~10 MB per benchmark episode,
            a paper-lite eval worker reached 12 GB); that is fixed (``spartn.sim.assets``) and one process now
            stays flat over 2,002 episodes (docs/reliability.md), but a future simulator or policy leak dies with
            its job.
        resources: what each Ray task asks for (:class:`Resources`; default 1 CPU, the default GPU share).
        device: the device the jobs run on, for the default GPU share (None: whether this process sees CUDA).
    Returns:
        ``[fn(job) for job in jobs]``. The first exception raised by a job is re-raised here.
    """
    jobs = list(jobs)
    if ray_address is not None:
        request = ray_request(workers, resources, num_gpus_per_task, fresh_process, device)
        return _map_ray(fn, jobs, workers, ray_address, request, desc, quiet)
    with progress_bar(quiet or not jobs, transient=True) as bar:
        task = bar.add_task(desc, total=len(jobs))
        if workers <= 1 or len(jobs) <= 1:
            out = []
            for job in jobs:
                out.append(fn(job))
                bar.advance(task)
            return out
        import multiprocessing as mp
        from concurrent.futures import ProcessPoolExecutor, as_completed

        from spartn.atomic import call_unless_stopped, init_pool_worker, workers_stopped_on_sigterm

        results: list[Any] = [None] * len(jobs)
        ctx = mp.get_context("spawn")
        stop = ctx.Event()
        with ProcessPoolExecutor(max_workers=min(workers, len(jobs)), mp_context=ctx,
                                 max_tasks_per_child=1 if fresh_process else None,
                                 initializer=init_pool_worker, initargs=(stop,)) as pool, \
                workers_stopped_on_sigterm(stop_event=stop):
            futures = {pool.submit(call_unless_stopped, fn, job): i for i, job in enumerate(jobs)}
            for fut in as_completed(futures):
                results[futures[fut]] = fut.result()
                bar.advance(task)
        return results


def ray_request(workers: int, resources: Resources | None = None, num_gpus_per_task: float | None = None,
                fresh_process: bool = False, device=None) -> dict:
    """The options of ``ray.remote`` for one stage's tasks: ``num_cpus``, ``num_gpus`` and, for leaky stages
    (``fresh_process``), ``max_calls=1`` so that Ray starts a fresh worker process for every task.

    >>> ray_request(4, Resources(cpus=2), device="cuda")
    {'num_cpus': 2.0, 'num_gpus': 0.25}
    >>> ray_request(4, Resources(cpus=1, gpus=0.5), fresh_process=True, device="cpu")
    {'num_cpus': 1.0, 'num_gpus': 0.0, 'max_calls': 1}
    """
    res = resources or Resources()
    gpus = num_gpus_per_task if num_gpus_per_task is not None else res.gpus
    gpus = float(default_num_gpus(workers, device) if gpus is None else gpus)
    if device is not None and str(device) == "cpu":
        gpus = 0.0  # a stage on the CPU never holds a GPU share, whatever its [resources] say (a CPU-only cluster)
    if gpus == 0 and device is not None and str(device).startswith("cuda"):
        # Ray would place the task anywhere and it would use cuda:0 of its node outside Ray's accounting.
        raise ValueError(f"jobs on {device} ask Ray for 0 GPUs: give their stage a GPU share ([resources] gpus)")
    request: dict[str, Any] = {"num_cpus": float(res.cpus), "num_gpus": gpus}
    if fresh_process:
        request["max_calls"] = 1
    return request


def _map_ray(fn, jobs, workers, ray_address, request, desc, quiet) -> list[Any]:
    if ray_address == "local":
        # Our own single-machine cluster needs no token. Ray reads this once, when it is first imported (2.61
        # does), so it is set before the import; a remote cluster's auth is left to the user.
        os.environ.setdefault("RAY_AUTH_MODE", "disabled")
    import ray

    started = False
    if not ray.is_initialized():
        kwargs: dict[str, Any] = {"include_dashboard": False, "log_to_driver": not quiet}
        if ray_address == "local":
            kwargs["num_cpus"] = max(1, math.ceil(max(1, workers) * request["num_cpus"]))  # `workers` tasks at once
        else:
            kwargs["address"] = ray_address
        ray.init(**kwargs)
        started = True
    if request["num_gpus"] > 0 and ray_address == "local" and not ray.cluster_resources().get("GPU"):
        if started:
            ray.shutdown()
        raise ValueError(f"{desc}: the tasks ask Ray for {request['num_gpus']:g} GPU each, but the local Ray cluster "
                         "has none (run the stage on the CPU: --device cpu)")
    remote = ray.remote(**request)(fn)
    try:
        with progress_bar(quiet or not jobs, transient=True) as bar:
            task = bar.add_task(desc, total=len(jobs))
            refs = [remote.remote(job) for job in jobs]
            index = {ref: i for i, ref in enumerate(refs)}
            results: list[Any] = [None] * len(jobs)
            pending = list(refs)
            while pending:
                done, pending = ray.wait(pending, num_returns=1)
                for ref in done:
                    results[index[ref]] = ray.get(ref)
                    bar.advance(task)
            return results
    finally:
        if started:
            ray.shutdown()


# ---------------------------------------------------------------------- remote clusters: the shared run folder
def _reads_token(job: tuple[str, str]) -> tuple[str, bool]:
    """(this node's address, whether ``path`` holds ``text`` here): a Ray task pinned to one node."""
    import ray

    path, text = job
    try:
        with open(path) as f:
            seen = f.read() == text
    except OSError:
        seen = False
    return ray.util.get_node_ip_address(), seen


def nodes_without(path: str, text: str) -> list[str]:
    """The addresses of the alive Ray nodes (of the cluster this process is connected to) on which ``path`` does
    not hold ``text``: one zero-CPU task pinned to each node reads it."""
    import ray
    from ray.util.scheduling_strategies import NodeAffinitySchedulingStrategy

    remote = ray.remote(num_cpus=0)(_reads_token)
    refs = [remote.options(scheduling_strategy=NodeAffinitySchedulingStrategy(node["NodeID"], soft=False))
            .remote((path, text)) for node in ray.nodes() if node.get("Alive")]
    return sorted(ip for ip, seen in ray.get(refs) if not seen)


_SHARED: dict[str, set] = {}  # cluster address → the folders this process found every node sees


def check_shared_folder(folder, ray_address: str | None) -> None:
    """On a remote cluster (``ray_address`` neither None nor ``"local"``), fail before any task runs unless every
    node sees ``folder`` at this same absolute path: nothing is shipped through Ray, tasks read their inputs and
    write their outputs there. Writes a token file there, has one task on each node read it, removes it; raises
    ``ValueError`` (one line, naming the nodes) otherwise. A no-op without Ray or on ``--ray local``, and for a
    folder inside one already checked on that cluster (the experiment checks its run folder, then its stages
    their sub-folders)."""
    if ray_address is None or ray_address == "local":
        return
    import uuid
    from pathlib import Path

    import ray

    folder = Path(folder).resolve()
    checked = _SHARED.setdefault(ray_address, set())
    if any(f == folder or f in folder.parents for f in checked):
        return
    folder.mkdir(parents=True, exist_ok=True)
    token = folder / f".spartn-shared-check-{uuid.uuid4().hex}"
    text = f"{os.uname().nodename} {token}"
    token.write_text(text)
    started = not ray.is_initialized()
    if started:
        ray.init(address=ray_address, include_dashboard=False, log_to_driver=False)
    try:
        missing = nodes_without(str(token), text)
    finally:
        token.unlink(missing_ok=True)
        if started:
            ray.shutdown()
    if missing:
        raise ValueError(f"--ray {ray_address}: node(s) {', '.join(missing)} do not see {folder} (nothing is shipped "
                         "through Ray: the run folder must be on a filesystem every node mounts at the same path)")
    checked.add(folder)
