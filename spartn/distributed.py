"""Per-demonstration jobs on a local process pool or on a Ray cluster (Algorithm 1's outer loop over τ ∈ D).

:func:`map_jobs` is generic: NeRF fitting (:func:`spartn.nerf.fit_many`), augmentation and experiments all
farm their per-demo work through it. ``fn`` must be a module-level (picklable) function of one argument;
results come back in job order whatever the backend.

* ``workers <= 1`` and no Ray: run in this process (simplest to debug, no pickling).
* ``workers > 1``: a ``spawn`` process pool (torch and fork do not mix).
* ``ray_address``: ``"local"`` starts a private local cluster; anything else is passed to
  ``ray.init(address=...)``. One task per job; each task asks for ``num_gpus_per_task`` GPUs — by default
  a fraction (1/workers) when this machine sees CUDA and 0 otherwise, because a GPU request on a CPU-only
  node never schedules. If Ray is already initialised (e.g. by a test), that connection is reused.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence
from typing import Any

from spartn.progress import progress_bar


def default_num_gpus(workers: int) -> float:
    """GPUs per Ray task: 1/workers of one GPU when CUDA is visible here, else 0 (schedulable on CPU nodes)."""
    try:
        import torch

        if torch.cuda.is_available():
            return 1.0 / max(1, workers)
    except ImportError:  # pragma: no cover - torch is a dependency
        pass
    return 0.0


def map_jobs(
    fn: Callable[[Any], Any],
    jobs: Sequence[Any],
    workers: int = 1,
    ray_address: str | None = None,
    num_gpus_per_task: float | None = None,
    desc: str = "jobs",
    quiet: bool = False,
    fresh_process: bool = False,
) -> list[Any]:
    """Apply ``fn`` to every job, serially, on a process pool, or as Ray tasks; results in job order.

    Args:
        fn: picklable module-level function of one job.
        jobs: the job descriptions (picklable; keep them small — paths and indices, not arrays).
        workers: parallel processes (pool) or the expected concurrency (Ray, for the GPU fraction).
        ray_address: None (no Ray), ``"local"`` or a cluster address for ``ray.init``.
        num_gpus_per_task: Ray GPU request per task; None → :func:`default_num_gpus`.
        desc: progress-bar label; quiet: no progress bar (also off when stderr is not a TTY).
        fresh_process: give every job its own pool process (``max_tasks_per_child=1``), so memory a job
            leaks dies with it. Simulator jobs need it: pybullet never frees explicit-vertex meshes on
            ``resetSimulation`` (~10 MB per benchmark episode), and a paper-lite eval worker reached 12 GB.
    Returns:
        ``[fn(job) for job in jobs]``. The first exception raised by a job is re-raised here.
    """
    jobs = list(jobs)
    if ray_address is not None:
        return _map_ray(fn, jobs, workers, ray_address, num_gpus_per_task, desc, quiet)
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

        results: list[Any] = [None] * len(jobs)
        with ProcessPoolExecutor(max_workers=min(workers, len(jobs)), mp_context=mp.get_context("spawn"),
                                 max_tasks_per_child=1 if fresh_process else None) as pool:
            futures = {pool.submit(fn, job): i for i, job in enumerate(jobs)}
            for fut in as_completed(futures):
                results[futures[fut]] = fut.result()
                bar.advance(task)
        return results


def _map_ray(fn, jobs, workers, ray_address, num_gpus_per_task, desc, quiet) -> list[Any]:
    if ray_address == "local":
        # Our own single-machine cluster needs no token. Ray reads this once, when it is first imported (2.61
        # does), so it is set before the import; a remote cluster's auth is left to the user.
        os.environ.setdefault("RAY_AUTH_MODE", "disabled")
    import ray

    started = False
    if not ray.is_initialized():
        kwargs: dict[str, Any] = {"include_dashboard": False, "log_to_driver": not quiet}
        if ray_address == "local":
            kwargs["num_cpus"] = max(1, workers)
        else:
            kwargs["address"] = ray_address
        ray.init(**kwargs)
        started = True
    gpus = default_num_gpus(workers) if num_gpus_per_task is None else float(num_gpus_per_task)
    remote = ray.remote(num_cpus=1, num_gpus=gpus)(fn)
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
