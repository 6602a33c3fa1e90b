"""The augmentation stage's entry point: ``augment(dataset, out, params)`` — Algorithm 1 over a whole dataset.

One job per source demo (fit the synthesizer, augment its window, write its shard), run on a local process
pool or Ray through :func:`spartn.distributed.map_jobs`; finished shards are skipped, so the stage resumes.
"""

from __future__ import annotations

import dataclasses
import os
import time
from dataclasses import dataclass
from pathlib import Path

from spartn.augment.pipeline import AugmentParams, augment_demo
from spartn.augment.synthesizers import make_synthesizer
from spartn.augment.writer import (
    merge_shards,
    params_hash,
    read_shard_stats,
    shard_dir,
    shard_is_done,
    shard_path,
    write_shard,
)
from spartn.data import demo_names, load_demos, read_meta, validate


@dataclass
class AugmentJob:
    dataset: str
    demo: str
    out: str
    params: AugmentParams
    synth_kwargs: dict
    digest: str
    #: torch intra-op threads in the worker: cores / workers, so parallel jobs do not oversubscribe the CPU.
    threads: int = 1


def fit_and_augment(demo, meta, synth, params: AugmentParams) -> tuple:
    """Fit ``synth`` on one demo and augment it; returns (augmented Demo, stats with ``samples``, ``clipped``,
    ``fit_seconds`` and ``augment_seconds``). The synthesizer's state is closed afterwards (oracle scenes)."""
    t0 = time.perf_counter()
    state = synth.fit(demo, meta.camera, meta.gripper_mask)
    t1 = time.perf_counter()
    out, stats = augment_demo(demo, meta.camera, meta.gripper_mask, synth, state, params, meta.action_scale)
    stats.update(fit_seconds=t1 - t0, augment_seconds=time.perf_counter() - t1)
    close = getattr(state, "close", None)
    if callable(close):
        close()
    return out, stats


def run_job(job: AugmentJob) -> dict:
    """Augment one demo into its shard (top-level so process pools and Ray can pickle it)."""
    import torch

    torch.set_num_threads(job.threads)
    (demo,), meta = load_demos(job.dataset, [job.demo], check=False)
    synth = make_synthesizer(job.params.synthesizer, **job.synth_kwargs)
    out, stats = fit_and_augment(demo, meta, synth, job.params)
    stats["demo"] = job.demo
    write_shard(shard_path(Path(job.out), job.demo), out, meta, job.digest, stats)
    return stats


def augment(
    dataset,
    out,
    params: AugmentParams | None = None,
    demos: list[int] | None = None,
    synth_kwargs: dict | None = None,
    workers: int = 1,
    ray_address: str | None = None,
    quiet: bool = False,
) -> dict:
    """Write the augmented set of ``dataset`` to ``out`` (DESIGN §3) and return a summary.

    Args:
        dataset: source DESIGN §3 file (validated, never modified).
        out: the augmented HDF5 to create.
        params: synthesizer, N_aug, α, β, window, seed.
        demos: source demo indices (default all).
        synth_kwargs: e.g. ``{"nerf_dir": "nerfs/"}`` for cached fields, ``{"poses": "colmap"}``.
    Returns:
        ``{"out", "samples", "clipped_fraction", "frames_per_second", "demos", "skipped"}``.
    """
    from spartn.distributed import map_jobs

    params = params or AugmentParams()
    if make_synthesizer(params.synthesizer, **(synth_kwargs or {})).rotation_only:
        # What HA really draws (pipeline docstring), so the file's attrs say so: camera-centre rotations.
        params = dataclasses.replace(params, pivot="cam", beta=0.0)
    dataset, out = Path(dataset), Path(out)
    if out.resolve() == dataset.resolve():
        raise ValueError(f"{out}: the augmented set must not overwrite its source dataset")
    validate(dataset)
    meta = read_meta(dataset)
    names = demo_names(dataset)
    if demos is not None:
        names = [n for n in names if int(n.rsplit("_", 1)[1]) in set(demos)]
    synth_kwargs = {k: (str(v) if isinstance(v, Path) else v) for k, v in (synth_kwargs or {}).items()}
    attrs = {**params.to_attrs(), "source": str(dataset.name), "synth_kwargs": synth_kwargs}
    digest = params_hash(dataset, attrs)
    shard_dir(out).mkdir(parents=True, exist_ok=True)
    todo = [n for n in names if not shard_is_done(shard_path(out, n), digest)]
    threads = max(1, (os.cpu_count() or 1) // max(1, workers))
    jobs = [AugmentJob(str(dataset), n, str(out), params, synth_kwargs, digest, threads) for n in todo]
    t0 = time.perf_counter()
    map_jobs(
        run_job, jobs, workers=workers, ray_address=ray_address, desc=f"augment ({params.synthesizer})", quiet=quiet
    )
    wall = time.perf_counter() - t0
    shards = [shard_path(out, n) for n in names]
    stats = [read_shard_stats(s) for s in shards]
    merge_shards(out, shards, meta, attrs, meta.valid)
    validate(out)
    samples = sum(s["samples"] for s in stats)
    clipped = sum(s["clipped"] for s in stats)
    render_time = sum(s["augment_seconds"] for s in stats)
    return {
        "out": str(out),
        "demos": len(names),
        "skipped": len(names) - len(todo),
        "samples": samples,
        "clipped_fraction": clipped / samples if samples else 0.0,
        "frames_per_second": samples / render_time if render_time > 0 else None,
        "fit_seconds_total": sum(s["fit_seconds"] for s in stats),
        "wall_seconds": wall,
    }
